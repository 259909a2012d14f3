#include "arrays.h"
#include "kinematics.h"

namespace romo::bind {
namespace {

std::vector<py::ssize_t> shape_of(const py::array& a) { return std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim()); }

// Leading shape of an array whose trailing dims must be `tail`.
std::vector<py::ssize_t> leading(const py::array& a, const char* name, const std::vector<py::ssize_t>& tail,
                                 const char* dims) {
  const auto s = shape_of(a);
  bool ok = s.size() >= tail.size();
  for (size_t i = 0; ok && i < tail.size(); ++i) ok = s[s.size() - tail.size() + i] == tail[i];
  if (!ok) fail(std::string(name) + ": expected shape " + dims + ", got " + shape_str(a));
  return std::vector<py::ssize_t>(s.begin(), s.end() - tail.size());
}

py::ssize_t count(const std::vector<py::ssize_t>& lead) {
  py::ssize_t n = 1;
  for (auto v : lead) n *= v;
  return n;
}

std::vector<py::ssize_t> concat(std::vector<py::ssize_t> a, const std::vector<py::ssize_t>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

Tree check_parents(const py::array& parents_in, py::ssize_t K) {
  const auto parents = int64_array(parents_in, "parents");
  check_shape(parents, "parents", {K}, "(K,) matching the joint axis");
  if (K < 1) fail("parents: expected at least one joint");
  const int64_t* p = parents.data();
  if (p[0] != -1) fail("parents[0] = " + std::to_string(p[0]) + ": expected -1 (joint 0 is the root)");
  for (py::ssize_t k = 1; k < K; ++k)
    if (p[k] < 0 || p[k] >= k)
      fail("parents[" + std::to_string(k) + "] = " + std::to_string(p[k]) + ": expected 0 <= parent < " + std::to_string(k) +
           " (one root, joints in topological order: every parent before its children)");
  return Tree(p, K);
}

template <class T>
Pair fk_t(const py::array& rot_in, const py::array& trans_in, const py::array& off_in, const Tree& tree) {
  const auto rot = contiguous<T>(rot_in);
  const auto trans = contiguous<T>(trans_in);
  const auto off = contiguous<T>(off_in);
  const py::ssize_t F = rot.shape(0), K = rot.shape(1);
  check_finite(rot.data(), F * K * 9, "local_rot");
  check_finite(trans.data(), F * 3, "root_trans");
  check_finite(off.data(), K * 3, "offsets");
  auto G = empty<T>({F, K, 3, 3});
  auto X = empty<T>({F, K, 3});
  T* g = G.mutable_data();
  T* x = X.mutable_data();
  {
    py::gil_scoped_release release;
    forward_kinematics<T>(rot.data(), trans.data(), off.data(), tree, F, g, x);
  }
  return Pair(G, X);
}

template <class T>
Pair ik_t(const py::array& joints_in, const py::array& twist_in, const py::array& off_in,
               const OptArray& weights_in, const Tree& tree, bool hybrid) {
  const auto J = contiguous<T>(joints_in);
  const auto tw = contiguous<T>(twist_in);
  const auto off = contiguous<T>(off_in);
  const py::ssize_t F = J.shape(0), K = J.shape(1);
  check_finite(J.data(), F * K * 3, "joints");
  check_finite(tw.data(), F * K * 2, "twist");
  check_finite(off.data(), K * 3, "offsets");
  for (py::ssize_t k = 1; k < K; ++k) {
    const T* o = off.data() + 3 * k;
    if (o[0] == 0 && o[1] == 0 && o[2] == 0)
      fail("offsets[" + std::to_string(k) + "] is zero: IK needs a non-zero rest bone for every non-root joint");
  }
  std::vector<T> w(K, T(1));
  if (weights_in.has_value()) {
    const py::array& wa = *weights_in;
    same_precision(wa, "child_weights", precision_of(joints_in, "joints"));
    check_shape(wa, "child_weights", {K}, "(K,)");
    const auto wc = contiguous<T>(wa);
    for (py::ssize_t k = 0; k < K; ++k) {
      if (!(wc.data()[k] >= 0) || !std::isfinite(wc.data()[k]))
        fail("child_weights[" + std::to_string(k) + "]: expected a finite weight >= 0");
      w[k] = wc.data()[k];
    }
    for (py::ssize_t k = 0; k < K; ++k) {
      if (tree.children[k].size() < 2) continue;
      T s = 0;
      for (auto c : tree.children[k]) s += w[c];
      if (!(s > 0)) fail("child_weights: the children of joint " + std::to_string(k) + " all have weight 0");
    }
  }
  auto R = empty<T>({F, K, 3, 3});
  auto trans = empty<T>({F, 3});
  T* r = R.mutable_data();
  T* t = trans.mutable_data();
  {
    py::gil_scoped_release release;
    inverse_kinematics<T>(J.data(), tw.data(), off.data(), w.data(), tree, F, hybrid, r, t);
  }
  return Pair(R, trans);
}

// Applies f(i) over the flattened leading axes with the GIL released.
template <class Fn>
void for_each_item(py::ssize_t n, Fn&& f) {
  py::gil_scoped_release release;
#pragma omp parallel for schedule(static) if (n > 4096)
  for (py::ssize_t i = 0; i < n; ++i) f(i);
}

template <class T>
py::array swing_t(const py::array& a_in, const py::array& b_in, const std::vector<py::ssize_t>& lead) {
  const auto a = contiguous<T>(a_in);
  const auto b = contiguous<T>(b_in);
  const py::ssize_t n = count(lead);
  check_finite(a.data(), 3 * n, "a");
  check_finite(b.data(), 3 * n, "b");
  auto out = empty<T>(concat(lead, {3, 3}));
  const T *pa = a.data(), *pb = b.data();
  T* o = out.mutable_data();
  for_each_item(n, [&](py::ssize_t i) {
    Eigen::Map<Mat3<T>>(o + 9 * i) = swing_rotation<T>(Eigen::Map<const Vec3<T>>(pa + 3 * i), Eigen::Map<const Vec3<T>>(pb + 3 * i));
  });
  return out;
}

template <class T>
py::array twist_rot_t(const py::array& u_in, const py::array& cs_in, const std::vector<py::ssize_t>& lead,
                      bool shared_axis) {
  const auto u = contiguous<T>(u_in);
  const auto cs = contiguous<T>(cs_in);
  const py::ssize_t n = count(lead);
  check_finite(u.data(), shared_axis ? 3 : 3 * n, "axis");
  check_finite(cs.data(), 2 * n, "cos_sin");
  auto out = empty<T>(concat(lead, {3, 3}));
  const T *pu = u.data(), *pc = cs.data();
  T* o = out.mutable_data();
  for_each_item(n, [&](py::ssize_t i) {
    Eigen::Map<Mat3<T>>(o + 9 * i) =
        twist_rotation<T>(Eigen::Map<const Vec3<T>>(pu + (shared_axis ? 0 : 3 * i)), pc[2 * i], pc[2 * i + 1]);
  });
  return out;
}

template <class T>
Pair twist_swing_t(const py::array& r_in, const py::array& u_in, const std::vector<py::ssize_t>& lead,
                        bool shared_axis) {
  const auto r = contiguous<T>(r_in);
  const auto u = contiguous<T>(u_in);
  const py::ssize_t n = count(lead);
  check_finite(r.data(), 9 * n, "rot");
  check_finite(u.data(), shared_axis ? 3 : 3 * n, "axis");
  for (py::ssize_t i = 0; i < (shared_axis ? 1 : n); ++i)
    if (!(Eigen::Map<const Vec3<T>>(u.data() + 3 * i).norm() > 0)) fail("axis: expected non-zero axes");
  auto S = empty<T>(concat(lead, {3, 3}));
  auto CS = empty<T>(concat(lead, {2}));
  const T *pr = r.data(), *pu = u.data();
  T *ps = S.mutable_data(), *pc = CS.mutable_data();
  for_each_item(n, [&](py::ssize_t i) {
    Eigen::Map<Mat3<T>>(ps + 9 * i) = twist_swing<T>(Eigen::Map<const Mat3<T>>(pr + 9 * i),
                                                     Eigen::Map<const Vec3<T>>(pu + (shared_axis ? 0 : 3 * i)),
                                                     pc[2 * i], pc[2 * i + 1]);
  });
  return Pair(S, CS);
}

template <class T>
py::array kabsch_t(const py::array& s_in, const py::array& d_in, const OptArray& w_in,
                   const std::vector<py::ssize_t>& lead, py::ssize_t M) {
  const auto s = contiguous<T>(s_in);
  const auto d = contiguous<T>(d_in);
  const py::ssize_t n = count(lead);
  check_finite(s.data(), n * M * 3, "src");
  check_finite(d.data(), n * M * 3, "dst");
  py::array_t<T, py::array::c_style> w;
  if (w_in.has_value()) {
    const py::array& wa = *w_in;
    same_precision(wa, "weights", precision_of(s_in, "src"));
    check_shape(wa, "weights", concat(lead, {M}), "(..., M) matching src");
    w = contiguous<T>(wa);
    for (py::ssize_t i = 0; i < n * M; ++i)
      if (!(w.data()[i] >= 0) || !std::isfinite(w.data()[i])) fail("weights: expected finite weights >= 0");
  }
  auto out = empty<T>(concat(lead, {3, 3}));
  const T *ps = s.data(), *pd = d.data(), *pw = !w_in.has_value() ? nullptr : w.data();
  T* o = out.mutable_data();
  for_each_item(n, [&](py::ssize_t i) {
    Eigen::Map<Mat3<T>>(o + 9 * i) = kabsch<T>(reinterpret_cast<const Vec3<T>*>(ps + i * M * 3),
                                               reinterpret_cast<const Vec3<T>*>(pd + i * M * 3),
                                               pw ? pw + i * M : nullptr, M);
  });
  return out;
}

// (..., 3) axes, either matching `lead` or a single shared (3,) axis.
bool axis_is_shared(const py::array& axis, const std::vector<py::ssize_t>& lead) {
  const auto al = leading(axis, "axis", {3}, "(..., 3) or (3,)");
  if (al.empty()) return true;
  if (al != lead) fail("axis: expected shape (3,) or " + shape_str(axis) + " to match the leading axes of the other input");
  return false;
}

}  // namespace

void bind_kinematics(py::module_& m) {
  m.def(
      "forward_kinematics",
      [](const ArrayLike& local_rot, const ArrayLike& root_trans, const ArrayLike& offsets, const ArrayLike& parents) {
        const Precision p = precision_of(local_rot, "local_rot");
        same_precision(root_trans, "root_trans", p);
        same_precision(offsets, "offsets", p);
        check_shape(local_rot, "local_rot", {-1, -1, 3, 3}, "(F, K, 3, 3)");
        const py::ssize_t F = local_rot.shape(0), K = local_rot.shape(1);
        check_shape(root_trans, "root_trans", {F, 3}, "(F, 3)");
        check_shape(offsets, "offsets", {K, 3}, "(K, 3)");
        const Tree tree = check_parents(parents, K);
        return p == Precision::f32 ? fk_t<float>(local_rot, root_trans, offsets, tree)
                                   : fk_t<double>(local_rot, root_trans, offsets, tree);
      },
      py::arg("local_rot"), py::arg("root_trans"), py::arg("offsets"), py::arg("parents"),
      R"doc(Forward kinematics (RoMo Eq. 4, read forwards).

G_0 = R_0, pos_0 = root_trans + offsets_0; G_k = G_parent R_k,
pos_k = pos_parent + G_parent offsets_k.

Args:
    local_rot: (F, K, 3, 3) local joint rotations (column vectors, parent <- joint).
    root_trans: (F, 3) root translation, metres.
    offsets: (K, 3) rest offset of each joint in its parent's frame, metres
        (offsets[0] is the root's rest position).
    parents: (K,) int, parents[0] = -1 and 0 <= parents[k] < k.

Returns:
    (global_rot, global_pos): (F, K, 3, 3) and (F, K, 3), same dtype.)doc");
  m.def(
      "inverse_kinematics",
      [](const ArrayLike& joints, const ArrayLike& twist, const ArrayLike& offsets, const ArrayLike& parents,
         const OptArray& child_weights, bool hybrid) {
        const Precision p = precision_of(joints, "joints");
        same_precision(twist, "twist", p);
        same_precision(offsets, "offsets", p);
        check_shape(joints, "joints", {-1, -1, 3}, "(F, K, 3)");
        const py::ssize_t F = joints.shape(0), K = joints.shape(1);
        check_shape(twist, "twist", {F, K, 2}, "(F, K, 2) as (cos, sin)");
        check_shape(offsets, "offsets", {K, 3}, "(K, 3)");
        const Tree tree = check_parents(parents, K);
        return p == Precision::f32 ? ik_t<float>(joints, twist, offsets, child_weights, tree, hybrid)
                                   : ik_t<double>(joints, twist, offsets, child_weights, tree, hybrid);
      },
      py::arg("joints"), py::arg("twist"), py::arg("offsets"), py::arg("parents"),
      py::arg("child_weights") = py::none(), py::arg("hybrid") = true,
      R"doc(Hybrid IK: joint positions and twists to local rotations (RoMo Sec. 3.3, Eq. 4).

Joints are solved in order; J'_k is the position of joint k under FK of the
rotations solved so far (J'_0 = J_0). A joint with one child c takes
R_k = swing(o_c, G_parent^T (J_c - J'_k)) twist(o_c, theta_k); with several
children, the weighted Kabsch rotation of its rest child directions onto the
observed ones (twist unused; the root's orientation by SVD this way); a leaf
its twist about its own offset o_k. hybrid=False is the naive variant that
uses J_k instead of J'_k, so parent errors accumulate.

Args:
    joints: (F, K, 3) global joint positions, metres.
    twist: (F, K, 2) twist per joint as (cos, sin), normalised here; (0, 0) is no twist.
    offsets: (K, 3) template rest offsets (non-zero for every k >= 1).
    parents: (K,) int as in forward_kinematics.
    child_weights: (K,) weight of each joint in its parent's Kabsch fit, or None for 1.
    hybrid: use FK positions J' (RoMo) rather than the observed J (naive).

Returns:
    (local_rot, root_trans): (F, K, 3, 3) and (F, 3) with root_trans = J_0 - offsets_0.
    forward_kinematics(local_rot, root_trans, offsets, parents) reproduces the joints
    exactly when they come from a skeleton with the template's bone lengths.)doc");
  m.def(
      "swing_rotation",
      [](const ArrayLike& a, const ArrayLike& b) -> py::array {
        const Precision p = precision_of(a, "a");
        same_precision(b, "b", p);
        const auto lead = leading(a, "a", {3}, "(..., 3)");
        if (leading(b, "b", {3}, "(..., 3)") != lead) fail("b: expected the shape of a, " + shape_str(a) + ", got " + shape_str(b));
        return p == Precision::f32 ? swing_t<float>(a, b, lead) : swing_t<double>(a, b, lead);
      },
      py::arg("a"), py::arg("b"),
      R"doc(Minimal rotation taking direction a to direction b (Rodrigues).

R = I + [v]x + [v]x^2 / (1 + c) with v = a x b, c = a . b for unit a, b (exact
at small angles, no division by sin); for c < 0 the equivalent (1 - c)[k]x^2,
k = v/|v|; antiparallel vectors turn by pi about an axis orthogonal to a.
A zero vector gives the identity.

Args:
    a, b: (..., 3) float32/float64 vectors of any non-zero length.

Returns:
    (..., 3, 3) rotations with R a/|a| = b/|b|.)doc");
  m.def(
      "twist_rotation",
      [](const ArrayLike& axis, const ArrayLike& cos_sin) -> py::array {
        const Precision p = precision_of(cos_sin, "cos_sin");
        same_precision(axis, "axis", p);
        const auto lead = leading(cos_sin, "cos_sin", {2}, "(..., 2)");
        const bool shared = axis_is_shared(axis, lead);
        return p == Precision::f32 ? twist_rot_t<float>(axis, cos_sin, lead, shared)
                                   : twist_rot_t<double>(axis, cos_sin, lead, shared);
      },
      py::arg("axis"), py::arg("cos_sin"),
      R"doc(Rotation about an axis by an angle given as (cos, sin).

R = c I + s [u]x + (1 - c) u u^T with u = axis/|axis| and (c, s) normalised first;
(0, 0) or a zero axis gives the identity.

Args:
    axis: (..., 3) or (3,) axes.
    cos_sin: (..., 2) angles as (cos, sin), any non-zero scale.

Returns:
    (..., 3, 3) rotations.)doc");
  m.def(
      "twist_swing",
      [](const ArrayLike& rot, const ArrayLike& axis) {
        const Precision p = precision_of(rot, "rot");
        same_precision(axis, "axis", p);
        const auto lead = leading(rot, "rot", {3, 3}, "(..., 3, 3)");
        const bool shared = axis_is_shared(axis, lead);
        return p == Precision::f32 ? twist_swing_t<float>(rot, axis, lead, shared)
                                   : twist_swing_t<double>(rot, axis, lead, shared);
      },
      py::arg("rot"), py::arg("axis"),
      R"doc(Swing-twist decomposition rot = swing @ twist(axis, theta).

The twist turns about the axis first (in rot's own frame), then the swing,
the minimal rotation taking axis to rot @ axis.

Args:
    rot: (..., 3, 3) rotations.
    axis: (..., 3) or (3,) non-zero twist axes.

Returns:
    (swing, cos_sin): (..., 3, 3) and (..., 2) = (cos theta, sin theta).)doc");
  m.def(
      "kabsch",
      [](const ArrayLike& src, const ArrayLike& dst, const OptArray& weights) -> py::array {
        const Precision p = precision_of(src, "src");
        same_precision(dst, "dst", p);
        if (src.ndim() < 2) fail("src: expected shape (..., M, 3), got " + shape_str(src));
        const auto lead = leading(src, "src", {src.shape(src.ndim() - 2), 3}, "(..., M, 3)");
        const py::ssize_t M = src.shape(src.ndim() - 2);
        if (shape_of(dst) != shape_of(src)) fail("dst: expected the shape of src, " + shape_str(src) + ", got " + shape_str(dst));
        if (M < 1) fail("src: expected at least one vector (M >= 1)");
        return p == Precision::f32 ? kabsch_t<float>(src, dst, weights, lead, M) : kabsch_t<double>(src, dst, weights, lead, M);
      },
      py::arg("src"), py::arg("dst"), py::arg("weights") = py::none(),
      R"doc(Weighted Kabsch: the rotation R minimising sum_i w_i |R src_i - dst_i|^2.

The vectors are used as given (centre point sets first). det(R) = +1 is
enforced (reflection fix: the smallest singular direction flips). Solved by a
3x3 SVD in float64.

Args:
    src, dst: (..., M, 3) vectors.
    weights: (..., M) non-negative weights, or None for 1.

Returns:
    (..., 3, 3) rotations, dtype of src.)doc");
}

}  // namespace romo::bind
