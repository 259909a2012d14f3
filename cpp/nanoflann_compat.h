// nanoflann renamed SearchParams to SearchParameters in 1.5; romo supports >= 1.4.
#pragma once
#include <nanoflann.hpp>

namespace romo {
#if NANOFLANN_VERSION >= 0x150
using SearchParams = nanoflann::SearchParameters;
#else
using SearchParams = nanoflann::SearchParams;
#endif
}  // namespace romo
