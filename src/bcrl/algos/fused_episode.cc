// One episode of per-step REINFORCE (with baseline) or A2C in one XLA FFI call, `--kernel fused`
// (bcrl.algos.fused builds and calls it; benchmarks/fused_step.py measures it): for each step
// t in the given order, the forward pass of the policy and value MLPs (1-3 ReLU or tanh hidden
// layers) at the current parameters, the hand-written backward pass, and one Adam or SGD step
// of each network (optionally clipped to a global norm), fused so that no gradient is ever
// stored; or one step per chunk of K steps (the chunk's gradient summed in one buffer); also
// the ablations --baseline frozen and --gradient-at episode-start. The policy is categorical
// (logits) or a diagonal Gaussian (the network gives the means; its log standard deviations are
// free parameters, stored after the dense layers, as jax.tree.leaves orders "log_std" after
// "Dense_*"). The math is bcrl.algos.reinforce's:
//   delta_t = G_t - V(s_t) (G_t without a value net);  policy loss -w_t delta_t log pi(a_t|s_t);
//   value loss 0.5 delta_t^2
// and A2C's (bcrl.algos.a2c), where the target bootstraps from the value net as it is now:
//   G_t = R_t + coef_t V(s_boot_t) (a constant for the gradient), and the policy loss gains
//   -c_H H(pi(.|s_t)) (the entropy bonus)
// and optax's (Adam's bias corrections applied as multiplications by their inverses).
// Parameters are flat float32 vectors in jax.tree.leaves order of a Flax MLP: Dense_0 bias,
// Dense_0 kernel (in x h1, row-major), Dense_1 bias, kernel, ...
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

// Elementary functions from IEEE-754's basic operations only (+ - * /, exact conversions,
// scaling by powers of two), evaluated in double and rounded once to float. libm's expf, logf,
// tanhf and powf pick their code by the CPU's features (FMA or not), so their last bits could
// differ between machines; these cannot (with -ffp-contract=off, which bcrl.algos.fused sets).
// Accuracy: within about an ulp of double before the rounding to float.
namespace portable {

constexpr double kLn2Hi = 6.93147180369123816490e-01;  // ln 2's high bits: k * kLn2Hi is exact
constexpr double kLn2Lo = 1.90821492927058770002e-10;

inline double pow2(int k) {  // 2^k for -1022 <= k <= 1023, built from its bits
  const uint64_t bits = static_cast<uint64_t>(k + 1023) << 52;
  double out;
  std::memcpy(&out, &bits, sizeof out);
  return out;
}

// 1/n!, n = 0..13: the Taylor coefficients of exp (constant-folded, correctly rounded)
constexpr double kInvFact[14] = {1.0,
                                 1.0,
                                 1.0 / 2,
                                 1.0 / 6,
                                 1.0 / 24,
                                 1.0 / 120,
                                 1.0 / 720,
                                 1.0 / 5040,
                                 1.0 / 40320,
                                 1.0 / 362880,
                                 1.0 / 3628800,
                                 1.0 / 39916800,
                                 1.0 / 479001600,
                                 1.0 / 6227020800.0};

// sum_{n=first}^{13} r^n / n! by Horner's rule (first 0: exp(r); first 1: exp(r) - 1)
inline double taylor(double r, int first) {
  double s = kInvFact[13];
  for (int n = 12; n >= first; --n) s = s * r + kInvFact[n];
  for (int n = 0; n < first; ++n) s = s * r;
  return s;
}

inline double exp(double x) {
  if (x != x) return x;
  if (x > 709.0) return HUGE_VAL;
  if (x < -708.0) return 0.0;  // far below float's range, whose results are all we need
  const double k = std::floor(x * 1.4426950408889634 + 0.5);  // floor is exact
  const double r = (x - k * kLn2Hi) - k * kLn2Lo;             // |r| <= 0.347: r^14/14! < 1e-17
  return taylor(r, 0) * pow2(static_cast<int>(k));
}

inline double log(double x) {  // x = m 2^e, m in [sqrt(1/2), sqrt(2)); log m = 2 atanh(s)
  if (x != x || x < 0.0) return NAN;
  if (x == 0.0) return -HUGE_VAL;
  if (x == HUGE_VAL) return x;
  int e = 0;
  double m = std::frexp(x, &e);  // exact: m in [0.5, 1)
  if (m < 0.70710678118654752440) {
    m = m * 2.0;
    e = e - 1;
  }
  const double s = (m - 1.0) / (m + 1.0);  // |s| <= 0.1716
  const double s2 = s * s;
  double t = 1.0 / 25;  // 2 (s + s^3/3 + ... + s^25/25): the next term is below 1e-19
  for (int n = 23; n >= 1; n -= 2) t = t * s2 + 1.0 / n;
  return e * kLn2Hi + (e * kLn2Lo + 2.0 * s * t);
}

inline double tanh(double x) {  // tanh |x| = expm1(2|x|) / (expm1(2|x|) + 2), the sign restored
  const double a = x < 0.0 ? -x : x;
  if (!(a < 20.0)) return x != x ? x : (x < 0.0 ? -1.0 : 1.0);  // float(tanh 20) is 1
  const double y = 2.0 * a;
  const double em1 = y < 0.5 ? taylor(y, 1) : exp(y) - 1.0;  // no cancellation either way
  const double t = em1 / (em1 + 2.0);
  return x < 0.0 ? -t : t;
}

inline float expf(float x) { return static_cast<float>(exp(x)); }
inline float logf(float x) { return static_cast<float>(log(x)); }
inline float tanhf(float x) { return static_cast<float>(tanh(x)); }

// b^n for an integer n >= 0 by repeated squaring (Adam's bias corrections b1^t, b2^t)
inline float powi(float b, int32_t n) {
  double out = 1.0, sq = b;
  for (int64_t k = n; k > 0; k >>= 1) {
    if (k & 1) out = out * sq;
    sq = sq * sq;
  }
  return static_cast<float>(out);
}

}  // namespace portable

// An MLP of 1-3 hidden layers: sizes[0] inputs, sizes[1..L] hidden, sizes[L+1] outputs.
struct Layout {
  std::vector<int64_t> sizes, b, w;  // per dense layer: offsets of its bias and kernel
  int64_t size = 0;
  Layout(int64_t in, const std::vector<int64_t>& hidden, int64_t out) {
    sizes.push_back(in);
    for (int64_t h : hidden) sizes.push_back(h);
    sizes.push_back(out);
    for (size_t l = 0; l + 1 < sizes.size(); ++l) {
      b.push_back(size);
      size += sizes[l + 1];
      w.push_back(size);
      size += sizes[l] * sizes[l + 1];
    }
  }
  size_t layers() const { return b.size(); }  // dense layers: hidden + 1
};

struct Pass {  // activations and deltas of one MLP at one step; z[l], a[l], dz[l] per hidden l
  std::vector<std::vector<float>> z, a, dz;
  std::vector<float> y, dy;
  explicit Pass(const Layout& l) : y(l.sizes.back()), dy(l.sizes.back()) {
    for (size_t k = 1; k + 1 < l.sizes.size(); ++k) {
      z.emplace_back(l.sizes[k]);
      a.emplace_back(l.sizes[k]);
      dz.emplace_back(l.sizes[k]);
    }
  }
};

// y = x W + b for row-major W (n_in x n_out): the inner loop runs over contiguous outputs.
inline void dense(const float* x, const float* w, const float* b, float* y, int64_t n_in,
                  int64_t n_out) {
  for (int64_t j = 0; j < n_out; ++j) y[j] = 0.0f;
  for (int64_t i = 0; i < n_in; ++i) {
    const float xi = x[i];
    const float* row = w + i * n_out;
    for (int64_t j = 0; j < n_out; ++j) y[j] += xi * row[j];
  }
  for (int64_t j = 0; j < n_out; ++j) y[j] += b[j];
}

// out[i] = sum_j W[i, j] d[j], with 8 independent partial sums so the compiler may vectorize
// without reassociating one sum.
inline void back_dense(const float* w, const float* d, float* out, int64_t n_in, int64_t n_out) {
  for (int64_t i = 0; i < n_in; ++i) {
    const float* row = w + i * n_out;
    float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    int64_t j = 0;
    for (; j + 8 <= n_out; j += 8)
      for (int k = 0; k < 8; ++k) acc[k] += row[j + k] * d[j + k];
    float s = 0.0f;
    for (int k = 0; k < 8; ++k) s += acc[k];
    for (; j < n_out; ++j) s += row[j] * d[j];
    out[i] = s;
  }
}

enum Activation : int64_t { kRelu = 0, kTanh = 1 };

void forward(const Layout& l, const float* p, const float* x, Pass& s, int64_t act) {
  const float* in = x;
  const size_t hidden = l.layers() - 1;
  for (size_t k = 0; k < hidden; ++k) {
    const int64_t n = l.sizes[k + 1];
    dense(in, p + l.w[k], p + l.b[k], s.z[k].data(), l.sizes[k], n);
    for (int64_t j = 0; j < n; ++j)
      s.a[k][j] = act == kTanh ? portable::tanhf(s.z[k][j]) : (s.z[k][j] > 0.0f ? s.z[k][j] : 0.0f);
    in = s.a[k].data();
  }
  dense(in, p + l.w[hidden], p + l.b[hidden], s.y.data(), l.sizes[hidden], l.sizes.back());
}

inline float sq(const float* v, int64_t n) {
  float t = 0.0f;
  for (int64_t i = 0; i < n; ++i) t += v[i] * v[i];
  return t;
}

// Deltas of the hidden layers from s.dy, with the parameters `p` the gradient is taken at.
// Returns the squared global norm of the gradient (|outer(in, d)|^2 = |in|^2 |d|^2 per kernel).
float backward(const Layout& l, const float* p, const float* x, Pass& s, int64_t act) {
  const size_t hidden = l.layers() - 1;
  const float* d = s.dy.data();
  int64_t n_d = l.sizes.back();
  float dd = sq(d, n_d);
  float total = sq(hidden ? s.a[hidden - 1].data() : x, l.sizes[hidden]) * dd + dd;
  for (size_t k = hidden; k-- > 0;) {
    const int64_t n = l.sizes[k + 1];
    back_dense(p + l.w[k + 1], d, s.dz[k].data(), n, n_d);
    for (int64_t j = 0; j < n; ++j)
      s.dz[k][j] *= act == kTanh ? 1.0f - s.a[k][j] * s.a[k][j] : (s.z[k][j] > 0.0f ? 1.0f : 0.0f);
    d = s.dz[k].data();
    n_d = n;
    dd = sq(d, n_d);
    total += sq(k ? s.a[k - 1].data() : x, l.sizes[k]) * dd + dd;
  }
  return total;
}

// One optimizer step, optax's math: Adam (mu = (1-b1) g + b1 mu; nu = (1-b2) g^2 + b2 nu;
// u = mu/bc1 / (sqrt(nu/bc2) + eps)) or SGD (u = -lr g); with max_norm > 0 the gradient is
// first clipped to that global norm (optax.clip_by_global_norm: g / norm * max_norm).
struct Step {
  bool adam;
  float lr, b1, b2, eps, bc1, bc2, clip;  // clip: max_norm / norm, or 0 for none
  // n elements with gradient scale * d[j] (restrict: p, m, v and d never overlap, so the loop
  // vectorizes)
  void row(float* __restrict__ p, float* __restrict__ m, float* __restrict__ v,
           const float* __restrict__ d, float scale, int64_t n) const {
    const float nlr = -lr;
    if (!adam) {
      for (int64_t j = 0; j < n; ++j) {
        const float g = clip > 0.0f ? (scale * d[j]) * clip : scale * d[j];
        p[j] = p[j] + nlr * g;
      }
      return;
    }
    // dividing by the bias corrections as multiplications by their inverses: one division and
    // one square root per parameter instead of three and one (results move by an ulp or so)
    const float c1 = 1.0f - b1, c2 = 1.0f - b2, r1 = 1.0f / bc1, r2 = 1.0f / bc2;
    for (int64_t j = 0; j < n; ++j) {
      const float g = clip > 0.0f ? (scale * d[j]) * clip : scale * d[j];
      const float mj = c1 * g + b1 * m[j];
      const float vj = c2 * (g * g) + b2 * v[j];
      m[j] = mj;
      v[j] = vj;
      p[j] = p[j] + nlr * ((mj * r1) / (std::sqrt(vj * r2) + eps));
    }
  }
  // a whole gradient, stored flat (chunks of K > 1 steps)
  void apply_flat(float* p, float* m, float* v, const float* g, int64_t n) const {
    row(p, m, v, g, 1.0f, n);
  }
  void apply(const Layout& l, float* p, float* m, float* v, const float* x, const Pass& s) const {
    const size_t hidden = l.layers() - 1;
    for (size_t k = l.layers(); k-- > 0;) {
      const float* in = k ? s.a[k - 1].data() : x;
      const float* d = k == hidden ? s.dy.data() : s.dz[k].data();
      const int64_t n_in = l.sizes[k], n_out = l.sizes[k + 1];
      for (int64_t i = 0; i < n_in; ++i)  // the kernel, gradient outer(in, d)
        row(p + l.w[k] + i * n_out, m + l.w[k] + i * n_out, v + l.w[k] + i * n_out, d, in[i],
            n_out);
      row(p + l.b[k], m + l.b[k], v + l.b[k], d, 1.0f, n_out);
    }
  }
};

// acc += this step's gradient (the chunk's gradient is the sum of its steps', all taken at
// the parameters the chunk began with)
void accumulate(const Layout& l, float* acc, const float* x, const Pass& s) {
  const size_t hidden = l.layers() - 1;
  for (size_t k = 0; k < l.layers(); ++k) {
    const float* in = k ? s.a[k - 1].data() : x;
    const float* d = k == hidden ? s.dy.data() : s.dz[k].data();
    const int64_t n_in = l.sizes[k], n_out = l.sizes[k + 1];
    for (int64_t i = 0; i < n_in; ++i) {
      float* row = acc + l.w[k] + i * n_out;
      for (int64_t j = 0; j < n_out; ++j) row[j] += in[i] * d[j];
    }
    for (int64_t j = 0; j < n_out; ++j) acc[l.b[k] + j] += d[j];
  }
}

Step step_at(bool adam, float lr, float b1, float b2, float eps, int32_t count, float max_norm,
             float sq_norm) {
  const float norm = std::sqrt(sq_norm);
  const float clip = max_norm > 0.0f && !(norm < max_norm) ? max_norm / norm : 0.0f;
  return Step{adam, lr, b1, b2, eps, 1.0f - portable::powi(b1, count),
              1.0f - portable::powi(b2, count), clip};
}

// What every seed of a call shares: the two MLPs' layouts and the attributes.
struct Setup {
  Layout lp, lv;
  int64_t in, n_actions, n_std, np_all, nv, nm_p, nm_v, act_w;
  bool gaussian, with_value, adam, frozen, at_start, bootstrap;
  int64_t activation, chunk;
  float lr_pi, lr_v, b1, b2, eps, max_norm, entropy;
};

// One seed's buffers: its episode (T steps) in, its parameters and Adam moments updated in
// place, its 4 summed statistics out.
struct Seed {
  const float *obs, *actions, *returns, *weights, *frozen_v, *boot_obs, *boot_coef;
  const int32_t* order;
  int32_t n;  // the episode's real length (the rest is padding)
  float *p, *pm, *pv, *q, *qm, *qv;
  int32_t* counts;
  float* stats;
};

void Episode(const Setup& u, const Seed& e) {
  const Layout &lp = u.lp, &lv = u.lv;
  const int64_t in = u.in, n_actions = u.n_actions, n_std = u.n_std;
  float *p = e.p, *pm = e.pm, *pv = e.pv, *q = e.q, *qm = e.qm, *qv = e.qv;
  // --gradient-at episode-start: every gradient at the parameters the episode began with
  std::vector<float> p0, q0;
  if (u.at_start) {
    p0.assign(p, p + u.np_all);
    q0.assign(q, q + u.nv);
  }
  const float* gp = u.at_start ? p0.data() : p;
  const float* gq = u.at_start ? q0.data() : q;
  int32_t count_pi = e.counts[0], count_v = e.counts[1];
  Pass sp(lp), sv(lv), sb(lv);  // sb: the value net at the state a target bootstraps from
  std::vector<float> d_std(n_std);  // d(policy loss)/d log_std of the current step
  const float half_log_2pi = portable::logf(2.0f * static_cast<float>(M_PI)) * 0.5f;
  double sums[4] = {0, 0, 0, 0};
  const bool with_value = u.with_value;
  // the gradient of step `t` at the parameters (gp, gq): deltas in sp, sv; the losses summed
  auto gradients = [&](int32_t t, float* n_pi, float* n_v) {
    const float* x = e.obs + t * in;
    forward(lp, gp, x, sp, u.activation);
    if (with_value) forward(lv, gq, x, sv, u.activation);
    float g_t = e.returns[t];
    if (u.bootstrap && e.boot_coef[t] != 0.0f) {  // A2C: R_t + coef_t V(s_boot), V as it is now
      forward(lv, gq, e.boot_obs + t * in, sb, u.activation);
      g_t = g_t + e.boot_coef[t] * sb.y[0];
    }
    const float delta = g_t - (with_value ? sv.y[0] : 0.0f);
    // --baseline frozen: the policy's advantage from the value net of the episode's start
    const float advantage = u.frozen ? g_t - e.frozen_v[t] : delta;
    const float coef = e.weights[t] * advantage;
    float logp = 0.0f;
    if (u.gaussian) {  // log N(a; mu, exp(ls)^2) = sum -z^2/2 - ls - log(2 pi)/2, z = (a - mu) e^-ls
      const float* a = e.actions + t * n_actions;
      const float* ls = gp + lp.size;
      for (int64_t i = 0; i < n_actions; ++i) {
        const float inv = portable::expf(-ls[i]);
        const float zi = (a[i] - sp.y[i]) * inv;
        logp += -0.5f * zi * zi - ls[i] - half_log_2pi;
        sp.dy[i] = -coef * zi * inv;        // d(-coef logp)/d mu = -coef z / sigma
        d_std[i] = -coef * (zi * zi - 1.0f);  // d(-coef logp)/d ls = -coef (z^2 - 1)
        if (u.entropy != 0.0f) {  // H = sum ls + log(2 pi e)/2: d(-c_H H)/d ls = -c_H
          d_std[i] += -u.entropy;
          sums[0] += -u.entropy * (ls[i] + half_log_2pi + 0.5f);
        }
      }
    } else {
      float mx = sp.y[0];
      for (int64_t a = 1; a < n_actions; ++a) mx = std::fmax(mx, sp.y[a]);
      float z = 0.0f;
      for (int64_t a = 0; a < n_actions; ++a) z += portable::expf(sp.y[a] - mx);
      const int32_t act = static_cast<int32_t>(e.actions[t]);
      const float log_z = portable::logf(z);
      logp = sp.y[act] - mx - log_z;
      for (int64_t a = 0; a < n_actions; ++a)  // d(-coef logp)/dlogits = coef (p - 1_a)
        sp.dy[a] = coef * (portable::expf(sp.y[a] - mx) / z - (a == act ? 1.0f : 0.0f));
      if (u.entropy != 0.0f) {  // H = -sum p log p: d(-c_H H)/dlogit_a = c_H p_a (log p_a + H)
        float h = 0.0f;
        for (int64_t a = 0; a < n_actions; ++a) {
          const float lp_a = sp.y[a] - mx - log_z;
          h -= portable::expf(lp_a) * lp_a;
        }
        for (int64_t a = 0; a < n_actions; ++a) {
          const float lp_a = sp.y[a] - mx - log_z;
          sp.dy[a] += u.entropy * portable::expf(lp_a) * (lp_a + h);
        }
        sums[0] += -u.entropy * h;
      }
    }
    *n_pi = backward(lp, gp, x, sp, u.activation) + sq(d_std.data(), n_std);
    sums[0] += -coef * logp;
    if (with_value) {
      sv.dy[0] = -delta;  // d(0.5 (G - v)^2)/dv
      *n_v = backward(lv, gq, x, sv, u.activation);
      sums[1] += 0.5f * delta * delta;
    }
    return x;
  };
  const float b1 = u.b1, b2 = u.b2, eps = u.eps, max_norm = u.max_norm;
  const int32_t n = e.n;
  if (u.chunk <= 1) {  // one optimizer step per step, applied as the gradient is formed
    for (int32_t k = 0; k < n; ++k) {
      float n_pi = 0.0f, n_v = 0.0f;
      const float* x = gradients(e.order[k], &n_pi, &n_v);
      const Step st = step_at(u.adam, u.lr_pi, b1, b2, eps, ++count_pi, max_norm, n_pi);
      st.apply(lp, p, pm, pv, x, sp);
      if (n_std) st.row(p + lp.size, pm + lp.size, pv + lp.size, d_std.data(), 1.0f, n_std);
      sums[2] += std::sqrt(n_pi);
      if (with_value) {
        step_at(u.adam, u.lr_v, b1, b2, eps, ++count_v, max_norm, n_v)
            .apply(lv, q, qm, qv, x, sv);
        sums[3] += std::sqrt(n_v);
      }
    }
  } else {  // --granularity chunk:K: one step per K consecutive steps of the order
    const int32_t chunk = static_cast<int32_t>(u.chunk);
    std::vector<float> acc_p(u.np_all), acc_v(u.nv);
    for (int32_t c0 = 0; c0 < n; c0 += chunk) {
      std::fill(acc_p.begin(), acc_p.end(), 0.0f);
      std::fill(acc_v.begin(), acc_v.end(), 0.0f);
      const int32_t c1 = std::min<int32_t>(n, c0 + chunk);
      for (int32_t k = c0; k < c1; ++k) {
        float n_pi = 0.0f, n_v = 0.0f;
        const float* x = gradients(e.order[k], &n_pi, &n_v);
        accumulate(lp, acc_p.data(), x, sp);
        for (int64_t i = 0; i < n_std; ++i) acc_p[lp.size + i] += d_std[i];
        if (with_value) accumulate(lv, acc_v.data(), x, sv);
      }
      const float n_pi = sq(acc_p.data(), u.np_all);
      step_at(u.adam, u.lr_pi, b1, b2, eps, ++count_pi, max_norm, n_pi)
          .apply_flat(p, pm, pv, acc_p.data(), u.np_all);
      sums[2] += std::sqrt(n_pi);
      if (with_value) {
        const float n_v = sq(acc_v.data(), u.nv);
        step_at(u.adam, u.lr_v, b1, b2, eps, ++count_v, max_norm, n_v)
            .apply_flat(q, qm, qv, acc_v.data(), u.nv);
        sums[3] += std::sqrt(n_v);
      }
    }
  }
  e.counts[0] = count_pi;
  e.counts[1] = count_v;
  for (int i = 0; i < 4; ++i) e.stats[i] = static_cast<float>(sums[i]);
}

template <typename R, typename A>
float* into(R& out, const A& in) {  // results alias their inputs where XLA allows
  float* o = out->typed_data();
  if (o != in.typed_data()) std::memcpy(o, in.typed_data(), in.element_count() * sizeof(float));
  return o;
}

// The seeds of a vmapped batch arrive together (vmap_method="broadcast_all": every buffer
// with the same leading batch dimensions); they are independent, so `threads` threads take
// them in turn, each seed's arithmetic the same as alone (results do not depend on threads).
ffi::Error EpisodeImpl(ffi::Buffer<ffi::F32> obs, ffi::Buffer<ffi::F32> actions,
                       ffi::Buffer<ffi::F32> returns, ffi::Buffer<ffi::F32> weights,
                       ffi::Buffer<ffi::S32> order, ffi::Buffer<ffi::S32> length,
                       ffi::Buffer<ffi::F32> frozen_v, ffi::Buffer<ffi::F32> boot_obs,
                       ffi::Buffer<ffi::F32> boot_coef, ffi::Buffer<ffi::F32> pol,
                       ffi::Buffer<ffi::F32> pol_m, ffi::Buffer<ffi::F32> pol_v,
                       ffi::Buffer<ffi::F32> val, ffi::Buffer<ffi::F32> val_m,
                       ffi::Buffer<ffi::F32> val_v, ffi::Buffer<ffi::S32> counts,
                       ffi::ResultBuffer<ffi::F32> pol_out, ffi::ResultBuffer<ffi::F32> pol_m_out,
                       ffi::ResultBuffer<ffi::F32> pol_v_out, ffi::ResultBuffer<ffi::F32> val_out,
                       ffi::ResultBuffer<ffi::F32> val_m_out,
                       ffi::ResultBuffer<ffi::F32> val_v_out,
                       ffi::ResultBuffer<ffi::S32> counts_out, ffi::ResultBuffer<ffi::F32> stats,
                       int64_t h1, int64_t h2, int64_t h3, int64_t n_actions, int64_t gaussian,
                       int64_t with_value,
                       int64_t activation, int64_t adam, int64_t frozen, int64_t at_start,
                       int64_t chunk, int64_t bootstrap,
                       float lr_pi, float lr_v, float b1, float b2, float eps, float max_norm,
                       float entropy, int64_t threads) {
  const int64_t in = obs.dimensions().back();
  std::vector<int64_t> hidden;
  for (int64_t h : {h1, h2, h3})
    if (h > 0) hidden.push_back(h);
  // n_actions: the categorical's actions, or the Gaussian's dimensions (its means' outputs)
  const Layout lp(in, hidden, n_actions), lv(in, hidden, 1);
  const int64_t n_std = gaussian ? n_actions : 0;  // log_std after the dense layers
  const int64_t np_all = lp.size + n_std;
  const int64_t nv = with_value ? lv.size : 0;
  const Setup u{lp, lv, in, n_actions, n_std, np_all, nv,
                adam ? np_all : 0, adam && with_value ? lv.size : 0, gaussian ? n_actions : 1,
                gaussian != 0, with_value != 0, adam != 0, frozen != 0, at_start != 0,
                bootstrap != 0, activation, chunk, lr_pi, lr_v, b1, b2, eps, max_norm, entropy};
  const int64_t batch = static_cast<int64_t>(length.element_count());
  const int64_t T = static_cast<int64_t>(returns.dimensions().back());
  if (static_cast<int64_t>(pol.element_count()) != batch * np_all ||
      (with_value && static_cast<int64_t>(val.element_count()) != batch * lv.size) ||
      static_cast<int64_t>(pol_m.element_count()) != batch * u.nm_p ||
      static_cast<int64_t>(val_m.element_count()) != batch * u.nm_v ||
      static_cast<int64_t>(obs.element_count()) != batch * T * in ||
      static_cast<int64_t>(boot_obs.element_count()) != batch * T * in ||
      static_cast<int64_t>(boot_coef.element_count()) != batch * T ||
      static_cast<int64_t>(actions.element_count()) != batch * T * u.act_w)
    return ffi::Error::InvalidArgument("parameter vectors do not fit the layout");
  float* p = into(pol_out, pol);
  float* pm = into(pol_m_out, pol_m);
  float* pv = into(pol_v_out, pol_v);
  float* q = into(val_out, val);
  float* qm = into(val_m_out, val_m);
  float* qv = into(val_v_out, val_v);
  int32_t* c = counts_out->typed_data();
  if (c != counts.typed_data()) std::memcpy(c, counts.typed_data(), batch * 2 * sizeof(int32_t));
  auto seed = [&](int64_t i) {
    return Seed{obs.typed_data() + i * T * in, actions.typed_data() + i * T * u.act_w,
                returns.typed_data() + i * T,  weights.typed_data() + i * T,
                frozen_v.typed_data() + i * T, boot_obs.typed_data() + i * T * in,
                boot_coef.typed_data() + i * T, order.typed_data() + i * T,
                length.typed_data()[i],        p + i * np_all,
                pm + i * u.nm_p,               pv + i * u.nm_p,
                q + i * nv,                    qm + i * u.nm_v,
                qv + i * u.nm_v,               c + 2 * i,
                stats->typed_data() + 4 * i};
  };
  const int64_t n_threads = std::max<int64_t>(1, std::min(threads, batch));
  if (n_threads == 1) {
    for (int64_t i = 0; i < batch; ++i) Episode(u, seed(i));
    return ffi::Error::Success();
  }
  std::vector<std::thread> pool;
  for (int64_t k = 0; k < n_threads; ++k)
    pool.emplace_back([&, k] {
      for (int64_t i = k; i < batch; i += n_threads) Episode(u, seed(i));
    });
  for (auto& t : pool) t.join();
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(BcrlReinforceEpisode, EpisodeImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::S32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Attr<int64_t>("h1")
                                  .Attr<int64_t>("h2")
                                  .Attr<int64_t>("h3")
                                  .Attr<int64_t>("n_actions")
                                  .Attr<int64_t>("gaussian")
                                  .Attr<int64_t>("with_value")
                                  .Attr<int64_t>("activation")
                                  .Attr<int64_t>("adam")
                                  .Attr<int64_t>("frozen")
                                  .Attr<int64_t>("at_start")
                                  .Attr<int64_t>("chunk")
                                  .Attr<int64_t>("bootstrap")
                                  .Attr<float>("lr_pi")
                                  .Attr<float>("lr_v")
                                  .Attr<float>("b1")
                                  .Attr<float>("b2")
                                  .Attr<float>("eps")
                                  .Attr<float>("max_norm")
                                  .Attr<float>("entropy")
                                  .Attr<int64_t>("threads"));
