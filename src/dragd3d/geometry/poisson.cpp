#include "dragd3d/geometry/poisson.h"

#include <ATen/Parallel.h>
#include <cholmod.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <limits>
#include <mutex>
#include <numeric>

#include "dragd3d/core/check.h"
#include "dragd3d/mesh/topology.h"

namespace dragd3d {

namespace {

// Two doubles in one SSE2 / NEON register (GCC/Clang vector extension; a scalar operand is
// broadcast). Loads and stores go through memcpy: unaligned, no aliasing questions.
using Pair = double __attribute__((vector_size(16)));
inline Pair load2(const double* p) {
  Pair v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store2(double* p, Pair v) { std::memcpy(p, &v, sizeof v); }

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define DRAGD3D_POISSON_AVX2 1
// Four doubles, for the AVX2 + FMA variants of the face loops only (the build targets baseline
// x86-64; those variants are compiled for AVX2 and picked at run time when the CPU has it).
using Quad = double __attribute__((vector_size(32)));
#define DRAGD3D_AVX2 __attribute__((target("avx2,fma")))
bool cpu_has_avx2() { return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"); }
#else
#define DRAGD3D_POISSON_AVX2 0
#endif

std::atomic<bool> g_avx2_allowed{true};  // detail::set_poisson_avx2_allowed
std::atomic<int> g_split_solve_min_vertices{20000};  // detail::set_split_solve_min_vertices
int split_solve_min_vertices() { return g_split_solve_min_vertices.load(); }
// From 20k free vertices, METIS's nested dissection leaves 10-23 % fewer nonzeros in the factor of
// these surface Laplacians than AMD (CHOLMOD's default pick), so the bandwidth-bound solves read that
// much less, for an analysis up to twice as long (subdivided elephant: 35k free vertices, factor
// 0.09 -> 0.17 s, step 16.1 -> 14.6 ms; 139k, 0.70 -> 0.85 s, solves 29.7 -> 25.1 ms). Below, AMD's
// analysis is the cheaper and the solves gain little (8.8k free vertices: 2.84 -> 2.80 ms).
std::atomic<int> g_nested_dissection_min_vertices{20000};

// The face loops run as this many fixed face ranges (at most that many threads), each forward
// range into its own accumulator: the sums, and so the results, do not depend on the thread count.
// Below kSplitFaces one range: measured on 2 cores (poisson_bench, 2 threads), splitting made the
// iteration slower at 3.3k and 9.9k faces (ratio to 2 raw solves 1.39 → 1.44–1.53 and 1.31 →
// 1.37: the fork/join and the woken thread cost more than half a loop) and faster at 89k and
// 560k (1.17–1.22 → 1.15, 1.10 → 1.07).
constexpr int kFaceRanges = 2;
constexpr Eigen::Index kSplitFaces = 32768;

// Column sums of a vertex-major [n, 3] array. Two vertices are three SIMD pairs, lanes (x, y),
// (z, x), (y, z); two such chains hide the add latency.
void column_sums(const double* X, int n, double out[3]) {
  Pair s[6] = {};
  int v = 0;
  for (; v + 4 <= n; v += 4)
    for (int j = 0; j < 6; ++j) s[j] += load2(X + 3 * v + 2 * j);
  for (int j = 0; j < 3; ++j) s[j] += s[j + 3];
  out[0] = s[0][0] + s[1][1];
  out[1] = s[0][1] + s[2][0];
  out[2] = s[1][0] + s[2][1];
  for (; v < n; ++v)
    for (int r = 0; r < 3; ++r) out[r] += X[3 * v + r];
}

// lo = min(lo, x_i), hi = max(hi, x_i) over x[0, count), as std::min / std::max; four SIMD
// chains each hide the latency.
void min_max(const double* x, int count, double& lo, double& hi) {
  Pair l[4], h[4];
  for (int j = 0; j < 4; ++j) l[j] = Pair{lo, lo}, h[j] = Pair{hi, hi};
  int i = 0;
  for (; i + 8 <= count; i += 8)
    for (int j = 0; j < 4; ++j) {
      const Pair v = load2(x + i + 2 * j);
      l[j] = v < l[j] ? v : l[j];
      h[j] = h[j] < v ? v : h[j];
    }
  for (int j = 0; j < 4; ++j)
    for (int k = 0; k < 2; ++k) lo = std::min(lo, l[j][k]), hi = std::max(hi, h[j][k]);
  for (; i < count; ++i) lo = std::min(lo, x[i]), hi = std::max(hi, x[i]);
}

// The face loops read, per face f: face_grad[6f, 6f + 6) = (A_f∇φ₁, A_f∇φ₂) (corner 0's gradient
// is minus their sum: Σ_i ∇φ_i = 0), and face_rows[3f, 3f + 3), where each corner's row starts in
// the [n_free + 1, 4] vertex-major scratch buffers (4 × the free vertex's reduced index; every
// fixed vertex → the spare last row). Four doubles per row: one AVX register, two SSE2/NEON ones;
// lane 3 is padding.

// acc[row] += (∇ᵀA·M)_row over faces [f_begin, f_end): vertex v_i of face f gets M_f · (A_f∇φ_i).
void accumulate_rhs(const double* __restrict M, const double* __restrict grad, const uint32_t* __restrict rows,
                    Eigen::Index f_begin, Eigen::Index f_end, double* acc) {
  for (Eigen::Index f = f_begin; f < f_end; ++f) {
    const double* Mf = M + 9 * f;
    const double* g = grad + 6 * f;
    const Pair gx = {g[0], g[3]}, gy = {g[1], g[4]}, gz = {g[2], g[5]};  // component k of (A∇φ₁, A∇φ₂)
    double* a0 = acc + rows[3 * f];
    double* a1 = acc + rows[3 * f + 1];
    double* a2 = acc + rows[3 * f + 2];
    for (int r = 0; r < 3; ++r) {
      const Pair c = Mf[3 * r] * gx + Mf[3 * r + 1] * gy + Mf[3 * r + 2] * gz;  // row r · (A∇φ₁, A∇φ₂)
      a0[r] -= c[0] + c[1];
      a1[r] += c[0];
      a2[r] += c[1];
    }
  }
}

// dM_f for faces [f_begin, f_end) from the adjoint solution y ([n_free + 1, 4], spare row zero).
// rhs = ∇ᵀA·M  ⇒  dℓ/dM_f = A_f Σ_i (dℓ/drhs)_{v_i} ⊗ ∇φ_i, and with Σ_i ∇φ_i = 0:
// dℓ/dM_f = (y₁ − y₀) ⊗ A∇φ₁ + (y₂ − y₀) ⊗ A∇φ₂.
void face_adjoint(const double* __restrict y, const double* __restrict grad, const uint32_t* __restrict rows,
                  Eigen::Index f_begin, Eigen::Index f_end, double* __restrict dM) {
  for (Eigen::Index f = f_begin; f < f_end; ++f) {
    double* out = dM + 9 * f;
    const double* g = grad + 6 * f;
    const Pair p1 = load2(g), p2 = load2(g + 3);  // components 0, 1 of A∇φ₁, A∇φ₂
    const double* y0 = y + rows[3 * f];
    const double* y1 = y + rows[3 * f + 1];
    const double* y2 = y + rows[3 * f + 2];
    for (int r = 0; r < 3; ++r) {
      const double d1 = y1[r] - y0[r], d2 = y2[r] - y0[r];
      store2(out + 3 * r, d1 * p1 + d2 * p2);
      out[3 * r + 2] = d1 * g[2] + d2 * g[5];
    }
  }
}

#if DRAGD3D_POISSON_AVX2
// accumulate_rhs with the columns of M_f in registers: each corner's share is one 4-wide
// read-modify-write instead of three scalar ones.
DRAGD3D_AVX2 void accumulate_rhs_avx2(const double* __restrict M, const double* __restrict grad,
                                      const uint32_t* __restrict rows, Eigen::Index f_begin, Eigen::Index f_end,
                                      double* acc) {
  for (Eigen::Index f = f_begin; f < f_end; ++f) {
    const double* Mf = M + 9 * f;
    const double* g = grad + 6 * f;
    Quad lo, hi;  // M_f[0..3], M_f[4..7]
    std::memcpy(&lo, Mf, sizeof lo);
    std::memcpy(&hi, Mf + 4, sizeof hi);
    const Quad last = {Mf[8], 0, 0, 0};
    const Quad c0 = __builtin_shufflevector(lo, hi, 0, 3, 6, 7);  // column k of M_f in lanes 0..2
    const Quad c1 = __builtin_shufflevector(lo, hi, 1, 4, 7, 7);
    const Quad c2 = __builtin_shufflevector(__builtin_shufflevector(lo, hi, 2, 5, 6, 7), last, 0, 1, 4, 5);
    const Quad v1 = g[0] * c0 + g[1] * c1 + g[2] * c2;  // M_f · A∇φ₁
    const Quad v2 = g[3] * c0 + g[4] * c1 + g[5] * c2;  // M_f · A∇φ₂
    double* a0 = acc + rows[3 * f];
    double* a1 = acc + rows[3 * f + 1];
    double* a2 = acc + rows[3 * f + 2];
    Quad t;
    std::memcpy(&t, a1, sizeof t);
    t += v1;
    std::memcpy(a1, &t, sizeof t);
    std::memcpy(&t, a2, sizeof t);
    t += v2;
    std::memcpy(a2, &t, sizeof t);
    std::memcpy(&t, a0, sizeof t);
    t -= v1 + v2;
    std::memcpy(a0, &t, sizeof t);
  }
}

// face_adjoint with row r of dM_f = d1_r·A∇φ₁ + d2_r·A∇φ₂ as one 4-wide store at 3r: lane 3
// lands on the next row (or face), which is written after it, so only the range's last face
// stores its last row as 2 + 1. Reads face_grad one double past face f's six (lane 3):
// face_grad carries one double of padding.
DRAGD3D_AVX2 void face_adjoint_avx2(const double* __restrict y, const double* __restrict grad,
                                    const uint32_t* __restrict rows, Eigen::Index f_begin, Eigen::Index f_end,
                                    double* __restrict dM) {
  for (Eigen::Index f = f_begin; f < f_end; ++f) {
    double* out = dM + 9 * f;
    const double* g = grad + 6 * f;
    Quad y0, y1, y2, g1, g2;
    std::memcpy(&y0, y + rows[3 * f], sizeof y0);
    std::memcpy(&y1, y + rows[3 * f + 1], sizeof y1);
    std::memcpy(&y2, y + rows[3 * f + 2], sizeof y2);
    std::memcpy(&g1, g, sizeof g1);
    std::memcpy(&g2, g + 3, sizeof g2);
    const Quad d1 = y1 - y0, d2 = y2 - y0;
    const Quad o0 = __builtin_shufflevector(d1, d1, 0, 0, 0, 0) * g1 + __builtin_shufflevector(d2, d2, 0, 0, 0, 0) * g2;
    const Quad o1 = __builtin_shufflevector(d1, d1, 1, 1, 1, 1) * g1 + __builtin_shufflevector(d2, d2, 1, 1, 1, 1) * g2;
    const Quad o2 = __builtin_shufflevector(d1, d1, 2, 2, 2, 2) * g1 + __builtin_shufflevector(d2, d2, 2, 2, 2, 2) * g2;
    std::memcpy(out, &o0, sizeof o0);
    std::memcpy(out + 3, &o1, sizeof o1);
    if (f + 1 < f_end) {
      std::memcpy(out + 6, &o2, sizeof o2);
    } else {
      std::memcpy(out + 6, &o2, 2 * sizeof(double));
      out[8] = o2[2];
    }
  }
}

// What "for v in [0, n): if (x > vmax) vmax = x, amax = v; if (x < vmin) vmin = x, amin = v" does
// per column r of a vertex-major [n, 3] array X, from the state passed in (whose vertex must come
// first: ties keep it). Four vertices are three registers; each lane keeps its extremes and the
// first block of four that reached them, and the lanes of one column are merged at the end.
DRAGD3D_AVX2 void arg_extrema_avx2(const double* __restrict X, int n, double vmax[3], int amax[3], double vmin[3],
                                   int amin[3]) {
  using Index = long long __attribute__((vector_size(32)));
  const double inf = std::numeric_limits<double>::infinity();
  Quad hi[3], lo[3];
  Index hi_block[3], lo_block[3];
  for (int k = 0; k < 3; ++k) {
    hi[k] = Quad{-inf, -inf, -inf, -inf};
    lo[k] = Quad{inf, inf, inf, inf};
    hi_block[k] = lo_block[k] = Index{-1, -1, -1, -1};
  }
  const int blocks = n / 4;
  for (int blk = 0; blk < blocks; ++blk) {
    const Index bb = {blk, blk, blk, blk};
    for (int k = 0; k < 3; ++k) {
      Quad v;
      std::memcpy(&v, X + 12 * static_cast<size_t>(blk) + 4 * k, sizeof v);
      const auto gt = v > hi[k], lt = v < lo[k];
      hi[k] = gt ? v : hi[k];
      hi_block[k] = gt ? bb : hi_block[k];
      lo[k] = lt ? v : lo[k];
      lo_block[k] = lt ? bb : lo_block[k];
    }
  }
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 4; ++j) {
      const int r = (4 * k + j) % 3, offset = (4 * k + j) / 3;  // column and vertex in the block
      if (hi_block[k][j] >= 0) {
        const int v = 4 * static_cast<int>(hi_block[k][j]) + offset;
        if (hi[k][j] > vmax[r] || (hi[k][j] == vmax[r] && v < amax[r])) vmax[r] = hi[k][j], amax[r] = v;
      }
      if (lo_block[k][j] >= 0) {
        const int v = 4 * static_cast<int>(lo_block[k][j]) + offset;
        if (lo[k][j] < vmin[r] || (lo[k][j] == vmin[r] && v < amin[r])) vmin[r] = lo[k][j], amin[r] = v;
      }
    }
  for (int v = 4 * blocks; v < n; ++v)
    for (int r = 0; r < 3; ++r) {
      const double x = X[3 * v + r];
      if (x > vmax[r]) vmax[r] = x, amax[r] = v;
      if (x < vmin[r]) vmin[r] = x, amin[r] = v;
    }
}
#endif

}  // namespace

struct PoissonSolver::Impl {
  PoissonOptions options;
  Eigen::MatrixXd V0;
  Eigen::MatrixXi F;
  SparseMatrixd G;           // ∇, 3m×n
  // The per-iteration products ∇ᵀA·W and A∇·g run as per-face loops over these (no 3m×3
  // temporaries: at 500k faces their page faults alone cost more than the triangular solves).
  std::vector<double> face_grad;  // 6 per face + 1 padding: A_f·∇φ_i, component k at 6f + 3(i−1) + k, i = 1, 2
  std::vector<uint32_t> face_rows;  // 3 per face: 4 × the corners' scratch rows (reduced index; fixed → n_free)
  Eigen::VectorXd mass;      // diag(A), 3m
  SparseMatrixd L;           // ∇ᵀA∇, n×n
  JacobianStack J0;
  std::vector<int> free_to_full;   // reduced index → vertex
  std::vector<int> full_to_free;   // vertex → reduced index, -1 when pinned / Dirichlet
  std::vector<int> fixed_list;     // pinned / Dirichlet vertices, increasing
  // Vertex-major [n_free + 1, 4] scratch of the face loops (one cache line per corner instead of
  // one per coordinate in CHOLMOD's column-major buffers): the forward's ∇ᵀA·M accumulators (one
  // per face range; the spare row collects the fixed vertices' sums, which are dropped), and the
  // adjoint's solution copy (the spare row stays zero: fixed vertices have y = 0).
  std::vector<double> acc, yv;
  bool avx2 = false;
  int face_ranges = 1;
  Eigen::Index face_range_begin(int c) const { return F.rows() * c / face_ranges; }
  bool anchors_all = false;        // one Soft group of every vertex (the re-centring loops then
                                   // run over the solution's columns directly)
  Eigen::MatrixXd X_fixed;         // fixed vertices: Dirichlet ones at their rest positions, the
                                   // Soft groups' pinned vertex at 0 (it solves to 0 before the shift)
  Eigen::MatrixXd hard_bias;       // −L_fb·X_fixed, added to the free right-hand side
  bool dirichlet = false;          // some vertex is held at its rest position (Hard anchors, pins)
  std::vector<char> is_dirichlet;  // per fixed_list entry
  // Soft translation groups: one per connected component without a Dirichlet vertex, translated
  // so that the bounding-box centre of its anchors (its ROI boundary vertices; all its vertices
  // when it has none) is the rest one.
  struct SoftGroup {
    std::vector<int> anchors;
    Eigen::RowVector3d centre;
  };
  std::vector<SoftGroup> groups;
  std::vector<int> vertex_group;   // per vertex: its Soft group, −1 in a Dirichlet component
  bool one_group = false;          // a single Soft group holds every vertex (one uniform shift)
  std::vector<double> shifts;      // scratch: 3 per group (the forward's shifts, the adjoint's sums)

  cholmod_common common{};
  cholmod_factor* factor = nullptr;
  std::mutex mutex;  // CHOLMOD's solve workspace is shared
  cholmod_dense* X = nullptr;
  cholmod_dense* Y = nullptr;
  cholmod_dense* E = nullptr;
  cholmod_dense* B = nullptr;
  // The split solve (large systems, two threads or more): columns 0–1 and column 2 of B solved at
  // the same time, each by its own CHOLMOD workspace; the factor is only read. Per column the
  // simplicial triangular solves do the same operations in the same order whatever the number of
  // right-hand sides, so the result is bit-equal to the three-column solve
  // (Poisson.SplitSolveIsBitEqualToTheThreeColumnSolve).
  bool split = false;
  bool nested_dissection = false;
  double factor_nonzeros = 0;
  cholmod_common common2{};
  cholmod_dense* X2 = nullptr;
  cholmod_dense* Y2 = nullptr;
  cholmod_dense* E2 = nullptr;
  std::vector<double> x_split;  // the two results side by side, column-major n_free×3

  ~Impl() {
    if (factor) cholmod_free_factor(&factor, &common);
    for (cholmod_dense** d : {&X, &Y, &E, &B})
      if (*d) cholmod_free_dense(d, &common);
    cholmod_finish(&common);
    if (split) {
      for (cholmod_dense** d : {&X2, &Y2, &E2})
        if (*d) cholmod_free_dense(d, &common2);
      cholmod_finish(&common2);
    }
  }

  int n() const { return static_cast<int>(V0.rows()); }
  int n_free() const { return static_cast<int>(free_to_full.size()); }

  double* rhs_buffer() {
    if (!B) B = cholmod_allocate_dense(n_free(), 3, n_free(), CHOLMOD_REAL, &common);
    return static_cast<double*>(B->x);
  }

  // X = L_r⁻¹ B in place of CHOLMOD's reused buffers (column-major n_free×3); returns X's data.
  const double* reduced_solve() {
    if (split && at::get_num_threads() >= 2) return split_solve();
    const int ok = cholmod_solve2(CHOLMOD_A, factor, B, nullptr, &X, nullptr, &Y, &E, &common);
    DRAGD3D_CHECK_AS(SolverError, ok && common.status == CHOLMOD_OK,
                     "Poisson solve: CHOLMOD solve failed (status {})", common.status);
    return static_cast<const double*>(X->x);
  }

  // The simplicial solve walks L once per call, one dependent row after another: at 140k free
  // vertices it is latency-bound, so two walks at once (2 + 1 columns) take about the time of one.
  const double* split_solve() {
    const size_t nf = static_cast<size_t>(n_free());
    cholmod_dense b01 = *B, b2 = *B;
    b01.ncol = 2;
    b01.nzmax = 2 * nf;
    b2.ncol = 1;
    b2.nzmax = nf;
    b2.x = static_cast<double*>(B->x) + 2 * nf;
    int ok[2] = {0, 0};
    at::parallel_for(0, 2, 1, [&](int64_t begin, int64_t end) {
      for (int64_t part = begin; part < end; ++part)
        ok[part] = part == 0 ? cholmod_solve2(CHOLMOD_A, factor, &b01, nullptr, &X, nullptr, &Y, &E, &common)
                             : cholmod_solve2(CHOLMOD_A, factor, &b2, nullptr, &X2, nullptr, &Y2, &E2, &common2);
    });
    DRAGD3D_CHECK_AS(SolverError, ok[0] && ok[1] && common.status == CHOLMOD_OK && common2.status == CHOLMOD_OK,
                     "Poisson solve: CHOLMOD solve failed (status {}, {})", common.status, common2.status);
    x_split.resize(3 * nf);
    std::copy_n(static_cast<const double*>(X->x), 2 * nf, x_split.data());
    std::copy_n(static_cast<const double*>(X2->x), nf, x_split.data() + 2 * nf);
    return x_split.data();
  }
};

PoissonSolver::PoissonSolver(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, PoissonOptions options)
    : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.options = std::move(options);
  s.V0 = V;
  s.F = F;
  s.G = gradient_operator(V, F);
  s.mass = mass_matrix_diagonal(V, F);
  const Eigen::Index m = F.rows();
  s.face_grad.assign(6 * m + 1, 0.0);
  for (int col = 0; col < s.G.outerSize(); ++col)
    for (SparseMatrixd::InnerIterator it(s.G, col); it; ++it) {
      const Eigen::Index f = it.row() / 3, k = it.row() % 3;
      for (int i = 1; i < 3; ++i)
        if (F(f, i) == col) s.face_grad[6 * f + 3 * (i - 1) + k] += s.mass[3 * f] * it.value();
    }
  s.L = cotangent_laplacian(V, F);
  s.J0 = face_jacobians(s.G, V);
  const int n = s.n();
  for (int a : s.options.anchor_vertices)
    DRAGD3D_CHECK(a >= 0 && a < n, "PoissonSolver: anchor vertex {} is out of range (mesh has {} vertices)", a, n);

  for (int a : s.options.pinned_vertices)
    DRAGD3D_CHECK(a >= 0 && a < n, "PoissonSolver: pinned vertex {} is out of range (mesh has {} vertices)", a, n);
  const bool hard_mode = s.options.boundary == BoundaryMode::Hard;
  if (hard_mode)
    DRAGD3D_CHECK(!s.options.anchor_vertices.empty() || !s.options.pinned_vertices.empty(),
                  "PoissonSolver: boundary \"hard\" needs ROI boundary vertices, and this region has "
                  "none (it is a whole component); use boundary \"soft\"");
  // A singular system would still factor (with a tiny pivot) and give garbage: every component
  // gets its translation fixed, by Dirichlet vertices or by its own Soft group.
  const std::vector<int> component = vertex_components(F, n);
  const int components = *std::max_element(component.begin(), component.end()) + 1;
  std::vector<char> fixed(n, 0), held(components, 0);
  auto hold = [&](int v) {
    fixed[v] = 2;  // Dirichlet
    held[component[v]] = 1;
  };
  for (int a : s.options.pinned_vertices) hold(a);
  if (hard_mode) {
    for (int a : s.options.anchor_vertices) hold(a);
    for (int c = 0; c < components; ++c)
      DRAGD3D_CHECK_AS(SolverError, held[c],
                       "Laplacian not positive definite: {} of the region's {} connected components "
                       "touch no boundary vertex, so boundary \"hard\" cannot fix them; use "
                       "boundary \"soft\"",
                       std::count(held.begin(), held.end(), 0), components);
  }
  std::vector<int> group_of(components, -1);
  for (int c = 0; c < components; ++c)
    if (!held[c]) {
      group_of[c] = static_cast<int>(s.groups.size());
      s.groups.emplace_back();
    }
  s.vertex_group.assign(n, -1);
  for (int v = 0; v < n; ++v) s.vertex_group[v] = group_of[component[v]];
  for (int a : s.options.anchor_vertices)
    if (s.vertex_group[a] >= 0) s.groups[s.vertex_group[a]].anchors.push_back(a);
  std::vector<char> pinned_group(s.groups.size(), 0);
  for (int v = 0; v < n; ++v) {
    const int g = s.vertex_group[v];
    if (g < 0) continue;
    if (!pinned_group[g]) {  // pin one vertex; the re-centring removes its arbitrariness
      pinned_group[g] = 1;
      fixed[v] = 1;
    }
  }
  for (size_t g = 0; g < s.groups.size(); ++g) {
    std::vector<int>& anchors = s.groups[g].anchors;
    if (anchors.empty())
      for (int v = 0; v < n; ++v)
        if (s.vertex_group[v] == static_cast<int>(g)) anchors.push_back(v);
    std::sort(anchors.begin(), anchors.end());
    anchors.erase(std::unique(anchors.begin(), anchors.end()), anchors.end());
    Eigen::RowVector3d lo = V.row(anchors[0]), hi = lo;
    for (int a : anchors) {
      lo = lo.cwiseMin(V.row(a));
      hi = hi.cwiseMax(V.row(a));
    }
    s.groups[g].centre = 0.5 * (lo + hi);
  }
  s.one_group = s.groups.size() == 1 && components == 1;
  s.full_to_free.assign(n, -1);
  std::vector<int>& fixed_list = s.fixed_list;
  for (int v = 0; v < n; ++v) {
    if (fixed[v]) {
      fixed_list.push_back(v);
      s.is_dirichlet.push_back(fixed[v] == 2);
      s.dirichlet = s.dirichlet || fixed[v] == 2;
    } else {
      s.full_to_free[v] = static_cast<int>(s.free_to_full.size());
      s.free_to_full.push_back(v);
    }
  }
  DRAGD3D_CHECK(s.n_free() > 0, "PoissonSolver: every vertex is fixed; nothing to solve");
  s.anchors_all = s.one_group && static_cast<int>(s.groups[0].anchors.size()) == n;
  s.face_ranges = F.rows() >= kSplitFaces ? kFaceRanges : 1;
  DRAGD3D_CHECK(s.n_free() < (1 << 30), "PoissonSolver: {} vertices is more than this solver indexes", n);
  const size_t rows = static_cast<size_t>(s.n_free()) + 1;
  s.acc.assign(4 * rows * s.face_ranges, 0.0);
  s.yv.assign(4 * rows, 0.0);
  s.face_rows.resize(3 * static_cast<size_t>(m));
  for (Eigen::Index f = 0; f < m; ++f)
    for (int c = 0; c < 3; ++c) {
      const int i = s.full_to_free[F(f, c)];
      s.face_rows[3 * f + c] = 4 * static_cast<uint32_t>(i >= 0 ? i : s.n_free());
    }
#if DRAGD3D_POISSON_AVX2
  s.avx2 = g_avx2_allowed.load() && cpu_has_avx2();
#endif
  std::vector<int> fixed_index(n, -1);
  for (size_t i = 0; i < fixed_list.size(); ++i) fixed_index[fixed_list[i]] = static_cast<int>(i);

  // Reduced L (free × free, lower triangle for CHOLMOD) and the free × fixed block.
  std::vector<Eigen::Triplet<double>> ff, fb;
  for (int col = 0; col < s.L.outerSize(); ++col)
    for (SparseMatrixd::InnerIterator it(s.L, col); it; ++it) {
      const int r = s.full_to_free[it.row()], c = s.full_to_free[it.col()];
      if (r >= 0 && c >= 0 && r >= c) ff.emplace_back(r, c, it.value());
      if (r >= 0 && c < 0) fb.emplace_back(r, fixed_index[it.col()], it.value());
    }
  SparseMatrixd Lr(s.n_free(), s.n_free());
  Lr.setFromTriplets(ff.begin(), ff.end());
  Lr.makeCompressed();
  SparseMatrixd L_fb(s.n_free(), static_cast<Eigen::Index>(fixed_list.size()));
  L_fb.setFromTriplets(fb.begin(), fb.end());
  s.X_fixed.resize(static_cast<Eigen::Index>(fixed_list.size()), 3);
  for (size_t i = 0; i < fixed_list.size(); ++i)
    s.X_fixed.row(static_cast<Eigen::Index>(i)) =
        s.is_dirichlet[i] ? Eigen::RowVector3d(V.row(fixed_list[i])) : Eigen::RowVector3d::Zero();
  s.hard_bias = -(L_fb * s.X_fixed);

  cholmod_start(&s.common);
  s.common.supernodal = CHOLMOD_SIMPLICIAL;  // measured faster than supernodal for 3 RHS here
  s.common.final_ll = false;                 // LDLᵀ
  s.common.print = 0;
  s.common.error_handler = nullptr;
  cholmod_sparse A{};
  A.nrow = A.ncol = static_cast<size_t>(s.n_free());
  A.nzmax = static_cast<size_t>(Lr.nonZeros());
  A.p = Lr.outerIndexPtr();
  A.i = Lr.innerIndexPtr();
  A.x = Lr.valuePtr();
  A.stype = -1;  // symmetric, lower triangle stored
  A.itype = CHOLMOD_INT;
  A.xtype = CHOLMOD_REAL;
  A.dtype = CHOLMOD_DOUBLE;
  A.sorted = 1;
  A.packed = 1;
  s.nested_dissection = s.n_free() >= g_nested_dissection_min_vertices.load();
  if (s.nested_dissection) {
    s.common.nmethods = 1;
    s.common.method[0].ordering = CHOLMOD_METIS;
  }
  s.factor = cholmod_analyze(&A, &s.common);
  if (!s.factor && s.nested_dissection && s.common.status == CHOLMOD_NOT_INSTALLED) {  // built without METIS
    s.nested_dissection = false;
    s.common.nmethods = 0;
    s.common.status = CHOLMOD_OK;
    s.factor = cholmod_analyze(&A, &s.common);
  }
  s.factor_nonzeros = s.common.lnz;
  DRAGD3D_CHECK_AS(SolverError, s.factor, "Poisson solver: CHOLMOD analysis failed (status {})", s.common.status);
  const int ok = cholmod_factorize(&A, s.factor, &s.common);
  DRAGD3D_CHECK_AS(SolverError, ok && s.common.status == CHOLMOD_OK,
                   "Laplacian not positive definite (CHOLMOD status {}): the region has degenerate "
                   "faces or unreferenced vertices; run `dragd3d info` on the mesh",
                   s.common.status);
  s.split = s.n_free() >= split_solve_min_vertices();
  if (s.split) {
    cholmod_start(&s.common2);
    s.common2.print = 0;
    s.common2.error_handler = nullptr;
  }
}

PoissonSolver::~PoissonSolver() = default;
PoissonSolver::PoissonSolver(PoissonSolver&&) noexcept = default;
PoissonSolver& PoissonSolver::operator=(PoissonSolver&&) noexcept = default;

int PoissonSolver::num_vertices() const { return impl_->n(); }
int PoissonSolver::num_faces() const { return static_cast<int>(impl_->F.rows()); }
const PoissonOptions& PoissonSolver::options() const { return impl_->options; }
const SparseMatrixd& PoissonSolver::gradient() const { return impl_->G; }
const Eigen::VectorXd& PoissonSolver::mass() const { return impl_->mass; }
double PoissonSolver::factor_nonzeros() const { return impl_->factor_nonzeros; }
bool PoissonSolver::nested_dissection() const { return impl_->nested_dissection; }
const SparseMatrixd& PoissonSolver::laplacian() const { return impl_->L; }
const Eigen::MatrixXd& PoissonSolver::rest_positions() const { return impl_->V0; }
const JacobianStack& PoissonSolver::rest_jacobians() const { return impl_->J0; }

void PoissonSolver::solve(const double* M, double* V_out) const {
  Impl& s = *impl_;
  const int nf = s.n_free();
  std::lock_guard<std::mutex> lock(s.mutex);
  // Right-hand side ∇ᵀA·M (+ the Dirichlet bias): vertex v_i of face f gets M_f · (A_f∇φ_i),
  // accumulated vertex-major per face range into the accumulators (zero on entry: the transpose
  // into CHOLMOD's column-major B below zeroes each row it reads, while it is in cache).
  const size_t stride = 4 * (static_cast<size_t>(nf) + 1);  // one accumulator
  at::parallel_for(0, s.face_ranges, 1, [&](int64_t c_begin, int64_t c_end) {
    for (int64_t c = c_begin; c < c_end; ++c) {
      double* acc = s.acc.data() + c * stride;
      const int ci = static_cast<int>(c);
      const Eigen::Index f_begin = s.face_range_begin(ci), f_end = s.face_range_begin(ci + 1);
#if DRAGD3D_POISSON_AVX2
      if (s.avx2) {
        accumulate_rhs_avx2(M, s.face_grad.data(), s.face_rows.data(), f_begin, f_end, acc);
        continue;
      }
#endif
      accumulate_rhs(M, s.face_grad.data(), s.face_rows.data(), f_begin, f_end, acc);
    }
  });
  double* b = s.rhs_buffer();
  double* acc = s.acc.data();
  const Pair zero = {0.0, 0.0};
  if (s.face_ranges == 1) {
    for (int i = 0; i < nf; ++i) {
      double* a = acc + 4 * static_cast<size_t>(i);
      b[i] = a[0];
      b[nf + i] = a[1];
      b[2 * nf + i] = a[2];
      store2(a, zero);
      store2(a + 2, zero);
    }
  } else {
    static_assert(kFaceRanges == 2);
    for (int i = 0; i < nf; ++i) {
      double* a = acc + 4 * static_cast<size_t>(i);
      double* a2 = a + stride;
      b[i] = a[0] + a2[0];
      b[nf + i] = a[1] + a2[1];
      b[2 * nf + i] = a[2] + a2[2];
      store2(a, zero);
      store2(a + 2, zero);
      store2(a2, zero);
      store2(a2 + 2, zero);
    }
  }
  for (int c = 0; c < s.face_ranges; ++c) std::fill_n(acc + c * stride + 4 * static_cast<size_t>(nf), 4, 0.0);
  if (s.dirichlet)
    for (int r = 0; r < 3; ++r) {
      const double* h = s.hard_bias.data() + static_cast<size_t>(r) * nf;
      double* br = b + static_cast<size_t>(r) * nf;
      for (int i = 0; i < nf; ++i) br[i] += h[i];
    }
  const double* x = s.reduced_solve();
  // Each Soft group is translated so that its anchors' bounding-box centre is the rest one. Its
  // pinned vertex solves to 0 before the shift.
  s.shifts.assign(3 * s.groups.size(), 0.0);
  for (size_t g = 0; g < s.groups.size(); ++g) {
    const Impl::SoftGroup& group = s.groups[g];
    double lo[3], hi[3];
    if (s.anchors_all) {
      for (int r = 0; r < 3; ++r) {
        lo[r] = hi[r] = 0.0;  // the pinned vertex
        min_max(x + static_cast<size_t>(r) * nf, nf, lo[r], hi[r]);
      }
    } else {
      for (int r = 0; r < 3; ++r) {
        const int fi = s.full_to_free[group.anchors[0]];
        lo[r] = hi[r] = fi >= 0 ? x[r * nf + fi] : 0.0;
      }
      for (int a : group.anchors) {
        const int fi = s.full_to_free[a];
        for (int r = 0; r < 3; ++r) {
          const double v = fi >= 0 ? x[r * nf + fi] : 0.0;
          lo[r] = std::min(lo[r], v);
          hi[r] = std::max(hi[r], v);
        }
      }
    }
    for (int r = 0; r < 3; ++r) s.shifts[3 * g + r] = group.centre[r] - 0.5 * (lo[r] + hi[r]);
  }
  static const double kNoShift[3] = {0, 0, 0};
  auto shift_of = [&](int v) {
    const int g = s.vertex_group[v];
    return g >= 0 ? s.shifts.data() + 3 * g : kNoShift;
  };
  if (s.one_group) {
    const double* shift = s.shifts.data();
    for (int i = 0; i < nf; ++i) {
      double* out = V_out + 3 * s.free_to_full[i];
      for (int r = 0; r < 3; ++r) out[r] = x[r * nf + i] + shift[r];
    }
  } else {
    for (int i = 0; i < nf; ++i) {
      const int v = s.free_to_full[i];
      const double* shift = shift_of(v);
      double* out = V_out + 3 * v;
      for (int r = 0; r < 3; ++r) out[r] = x[r * nf + i] + shift[r];
    }
  }
  for (size_t j = 0; j < s.fixed_list.size(); ++j) {
    const int v = s.fixed_list[j];
    const double* shift = shift_of(v);
    for (int r = 0; r < 3; ++r)
      V_out[3 * v + r] = s.is_dirichlet[j] ? s.X_fixed(static_cast<Eigen::Index>(j), r) : shift[r];
  }
}

void PoissonSolver::solve_adjoint(const double* dV, const double* V_solved, double* dM) const {
  Impl& s = *impl_;
  const int nf = s.n_free(), n = s.n();
  std::lock_guard<std::mutex> lock(s.mutex);
  // Σ_v dV over each Soft group's vertices (the gradient its shift collects).
  std::vector<double>& total = s.shifts;
  total.assign(3 * s.groups.size(), 0.0);
  if (s.one_group) {
    column_sums(dV, n, total.data());
  } else {
    for (int v = 0; v < n; ++v) {
      const int g = s.vertex_group[v];
      if (g < 0) continue;
      for (int r = 0; r < 3; ++r) total[3 * g + r] += dV[3 * v + r];
    }
  }
  double* b = s.rhs_buffer();
  for (int i = 0; i < nf; ++i) {
    const double* g = dV + 3 * s.free_to_full[i];
    b[i] = g[0];
    b[nf + i] = g[1];
    b[2 * nf + i] = g[2];
  }
  for (size_t gi = 0; gi < s.groups.size(); ++gi) {
    const std::vector<int>& anchors = s.groups[gi].anchors;
    // Re-centring V = x − (max_a x + min_a x)/2 + c₀: the first arg-max / arg-min anchor of each
    // coordinate carries −½ of the group's total gradient (a subgradient at ties).
    double vmax[3], vmin[3];
    int amax[3], amin[3];
    for (int r = 0; r < 3; ++r) {
      amax[r] = amin[r] = anchors[0];
      vmax[r] = vmin[r] = V_solved[3 * anchors[0] + r];
    }
    if (s.anchors_all) {
#if DRAGD3D_POISSON_AVX2
      if (s.avx2) arg_extrema_avx2(V_solved, n, vmax, amax, vmin, amin);
      else
#endif
      for (int v = 0; v < n; ++v)
        for (int r = 0; r < 3; ++r) {
          const double x = V_solved[3 * v + r];
          if (x > vmax[r]) vmax[r] = x, amax[r] = v;
          if (x < vmin[r]) vmin[r] = x, amin[r] = v;
        }
    } else {
      for (int a : anchors)
        for (int r = 0; r < 3; ++r) {
          const double x = V_solved[3 * a + r];
          if (x > vmax[r]) vmax[r] = x, amax[r] = a;
          if (x < vmin[r]) vmin[r] = x, amin[r] = a;
        }
    }
    for (int r = 0; r < 3; ++r)
      for (int a : {amax[r], amin[r]})
        if (s.full_to_free[a] >= 0) b[r * nf + s.full_to_free[a]] -= 0.5 * total[3 * gi + r];
  }
  const double* y = s.reduced_solve();  // L symmetric: the adjoint is one more solve
  double* yv = s.yv.data();              // vertex-major copy; the spare (fixed) row stays 0
  for (int i = 0; i < nf; ++i) {
    double* o = yv + 4 * static_cast<size_t>(i);
    o[0] = y[i];
    o[1] = y[nf + i];
    o[2] = y[2 * nf + i];
  }
  at::parallel_for(0, s.face_ranges, 1, [&](int64_t c_begin, int64_t c_end) {
    const Eigen::Index f_begin = s.face_range_begin(static_cast<int>(c_begin));
    const Eigen::Index f_end = s.face_range_begin(static_cast<int>(c_end));
#if DRAGD3D_POISSON_AVX2
    if (s.avx2) return face_adjoint_avx2(yv, s.face_grad.data(), s.face_rows.data(), f_begin, f_end, dM);
#endif
    face_adjoint(yv, s.face_grad.data(), s.face_rows.data(), f_begin, f_end, dM);
  });
}

Eigen::MatrixXd PoissonSolver::solve(const JacobianStack& M) const {
  DRAGD3D_CHECK(M.rows() == 3 * num_faces(), "PoissonSolver::solve: M has {} rows, expected 3·#F = {}", M.rows(),
                3 * num_faces());
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> V(num_vertices(), 3);
  solve(M.data(), V.data());
  return V;
}

JacobianStack PoissonSolver::solve_adjoint(const Eigen::MatrixXd& dV, const Eigen::MatrixXd& V_solved) const {
  const int n = num_vertices();
  DRAGD3D_CHECK(dV.rows() == n && dV.cols() == 3, "PoissonSolver::solve_adjoint: dV is {}×{}, expected {}×3",
                dV.rows(), dV.cols(), n);
  DRAGD3D_CHECK(V_solved.rows() == n && V_solved.cols() == 3,
                "PoissonSolver::solve_adjoint: V_solved is {}×{}, expected {}×3", V_solved.rows(), V_solved.cols(), n);
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> g = dV, X = V_solved;
  JacobianStack dM(3 * num_faces(), 3);
  solve_adjoint(g.data(), X.data(), dM.data());
  return dM;
}

Eigen::MatrixXd PoissonSolver::solve_raw(const Eigen::MatrixXd& b) const {
  Impl& s = *impl_;
  DRAGD3D_CHECK(b.rows() == s.n() && b.cols() == 3, "PoissonSolver::solve_raw: b is {}×{}, expected {}×3",
                b.rows(), b.cols(), s.n());
  const int nf = s.n_free();
  std::lock_guard<std::mutex> lock(s.mutex);
  double* B = s.rhs_buffer();
  for (int i = 0; i < nf; ++i)
    for (int r = 0; r < 3; ++r) B[r * nf + i] = b(s.free_to_full[i], r);
  const double* x = s.reduced_solve();
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(s.n(), 3);
  for (int i = 0; i < nf; ++i)
    for (int r = 0; r < 3; ++r) out(s.free_to_full[i], r) = x[r * nf + i];
  return out;
}

namespace detail {

void set_poisson_avx2_allowed(bool allowed) { g_avx2_allowed = allowed; }

int set_split_solve_min_vertices(int vertices) { return g_split_solve_min_vertices.exchange(vertices); }

int set_nested_dissection_min_vertices(int vertices) { return g_nested_dissection_min_vertices.exchange(vertices); }

}  // namespace detail

}  // namespace dragd3d
