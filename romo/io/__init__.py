"""File formats. Only this package knows units and axes of files; everything
it returns is metres, Z up, frames first (docs/conventions.md)."""
