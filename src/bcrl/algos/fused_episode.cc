// One episode of per-step REINFORCE (with baseline) in one XLA FFI call, `--kernel fused`
// (bcrl.algos.fused builds and calls it; benchmarks/fused_step.py measures it): for each step
// t in the given order, the forward pass of the policy and value MLPs (2 ReLU hidden layers)
// at the current parameters, the hand-written backward pass, and one Adam step of each
// network, fused so that no gradient is ever stored. The math is bcrl.algos.reinforce's:
//   delta_t = G_t - V(s_t) (G_t without a value net);  policy loss -w_t delta_t log pi(a_t|s_t);
//   value loss 0.5 delta_t^2
// and optax.adam's (the bias corrections applied as multiplications by their inverses). Parameters are flat float32 vectors in jax.tree.leaves order of
// a Flax MLP: Dense_0 bias, Dense_0 kernel (in x h1, row-major), Dense_1 bias, kernel, Dense_2.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

struct Layout {
  int64_t in, h1, h2, out, b0, w0, b1, w1, b2, w2, size;
  Layout(int64_t in_, int64_t h1_, int64_t h2_, int64_t out_)
      : in(in_), h1(h1_), h2(h2_), out(out_) {
    b0 = 0;
    w0 = b0 + h1;
    b1 = w0 + in * h1;
    w1 = b1 + h2;
    b2 = w1 + h1 * h2;
    w2 = b2 + out;
    size = w2 + h2 * out;
  }
};

struct Pass {  // activations and deltas of one MLP at one step
  std::vector<float> z1, a1, z2, a2, y, dy, dz2, dz1;
  explicit Pass(const Layout& l)
      : z1(l.h1), a1(l.h1), z2(l.h2), a2(l.h2), y(l.out), dy(l.out), dz2(l.h2), dz1(l.h1) {}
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

void forward(const Layout& l, const float* p, const float* x, Pass& s) {
  dense(x, p + l.w0, p + l.b0, s.z1.data(), l.in, l.h1);
  for (int64_t j = 0; j < l.h1; ++j) s.a1[j] = s.z1[j] > 0.0f ? s.z1[j] : 0.0f;
  dense(s.a1.data(), p + l.w1, p + l.b1, s.z2.data(), l.h1, l.h2);
  for (int64_t j = 0; j < l.h2; ++j) s.a2[j] = s.z2[j] > 0.0f ? s.z2[j] : 0.0f;
  dense(s.a2.data(), p + l.w2, p + l.b2, s.y.data(), l.h2, l.out);
}

// Deltas of the hidden layers from s.dy, with the parameters before this step's update.
// Returns the squared global norm of the gradient.
float backward(const Layout& l, const float* p, const float* x, Pass& s) {
  back_dense(p + l.w2, s.dy.data(), s.dz2.data(), l.h2, l.out);
  for (int64_t j = 0; j < l.h2; ++j) s.dz2[j] = s.z2[j] > 0.0f ? s.dz2[j] : 0.0f;
  back_dense(p + l.w1, s.dz2.data(), s.dz1.data(), l.h1, l.h2);
  for (int64_t j = 0; j < l.h1; ++j) s.dz1[j] = s.z1[j] > 0.0f ? s.dz1[j] : 0.0f;
  auto sq = [](const float* v, int64_t n) {
    float t = 0.0f;
    for (int64_t i = 0; i < n; ++i) t += v[i] * v[i];
    return t;
  };
  const float dy2 = sq(s.dy.data(), l.out), dz22 = sq(s.dz2.data(), l.h2),
              dz12 = sq(s.dz1.data(), l.h1);
  return sq(s.a2.data(), l.h2) * dy2 + dy2 + sq(s.a1.data(), l.h1) * dz22 + dz22 +
         sq(x, l.in) * dz12 + dz12;
}

struct Adam {
  float lr, b1, b2, eps, bc1, bc2;
  // optax: mu = (1-b1) g + b1 mu; nu = (1-b2) g^2 + b2 nu; u = mu/bc1 / (sqrt(nu/bc2) + eps)
  // n elements with gradient scale * d[j] (restrict: p, m, v and d never overlap, so the loop
  // vectorizes)
  void row(float* __restrict__ p, float* __restrict__ m, float* __restrict__ v,
           const float* __restrict__ d, float scale, int64_t n) const {
    // dividing by the bias corrections as multiplications by their inverses: one division and
    // one square root per parameter instead of three and one (results move by an ulp or so)
    const float c1 = 1.0f - b1, c2 = 1.0f - b2, nlr = -lr, r1 = 1.0f / bc1, r2 = 1.0f / bc2;
    for (int64_t j = 0; j < n; ++j) {
      const float g = scale * d[j];
      const float mj = c1 * g + b1 * m[j];
      const float vj = c2 * (g * g) + b2 * v[j];
      m[j] = mj;
      v[j] = vj;
      p[j] = p[j] + nlr * ((mj * r1) / (std::sqrt(vj * r2) + eps));
    }
  }
  // W (n_in x n_out) with gradient outer(x, d)
  void outer(float* p, float* m, float* v, const float* x, const float* d, int64_t n_in,
             int64_t n_out) const {
    for (int64_t i = 0; i < n_in; ++i)
      row(p + i * n_out, m + i * n_out, v + i * n_out, d, x[i], n_out);
  }
  void bias(float* p, float* m, float* v, const float* d, int64_t n) const {
    row(p, m, v, d, 1.0f, n);
  }
  void apply(const Layout& l, float* p, float* m, float* v, const float* x, const Pass& s) const {
    outer(p + l.w2, m + l.w2, v + l.w2, s.a2.data(), s.dy.data(), l.h2, l.out);
    bias(p + l.b2, m + l.b2, v + l.b2, s.dy.data(), l.out);
    outer(p + l.w1, m + l.w1, v + l.w1, s.a1.data(), s.dz2.data(), l.h1, l.h2);
    bias(p + l.b1, m + l.b1, v + l.b1, s.dz2.data(), l.h2);
    outer(p + l.w0, m + l.w0, v + l.w0, x, s.dz1.data(), l.in, l.h1);
    bias(p + l.b0, m + l.b0, v + l.b0, s.dz1.data(), l.h1);
  }
};

Adam adam_at(float lr, float b1, float b2, float eps, int32_t count) {
  const float c = static_cast<float>(count);
  return Adam{lr, b1, b2, eps, 1.0f - std::pow(b1, c), 1.0f - std::pow(b2, c)};
}

template <typename R, typename A>
float* into(R& out, const A& in, int64_t n) {  // results alias their inputs where XLA allows
  float* o = out->typed_data();
  if (o != in.typed_data()) std::memcpy(o, in.typed_data(), n * sizeof(float));
  return o;
}

ffi::Error EpisodeImpl(ffi::Buffer<ffi::F32> obs, ffi::Buffer<ffi::S32> actions,
                       ffi::Buffer<ffi::F32> returns, ffi::Buffer<ffi::F32> weights,
                       ffi::Buffer<ffi::S32> order, ffi::Buffer<ffi::S32> length,
                       ffi::Buffer<ffi::F32> pol, ffi::Buffer<ffi::F32> pol_m,
                       ffi::Buffer<ffi::F32> pol_v, ffi::Buffer<ffi::F32> val,
                       ffi::Buffer<ffi::F32> val_m, ffi::Buffer<ffi::F32> val_v,
                       ffi::Buffer<ffi::S32> counts, ffi::ResultBuffer<ffi::F32> pol_out,
                       ffi::ResultBuffer<ffi::F32> pol_m_out, ffi::ResultBuffer<ffi::F32> pol_v_out,
                       ffi::ResultBuffer<ffi::F32> val_out, ffi::ResultBuffer<ffi::F32> val_m_out,
                       ffi::ResultBuffer<ffi::F32> val_v_out,
                       ffi::ResultBuffer<ffi::S32> counts_out, ffi::ResultBuffer<ffi::F32> stats,
                       int64_t h1, int64_t h2, int64_t n_actions, int64_t with_value,
                       float lr_pi, float lr_v, float b1, float b2, float eps) {
  const int64_t in = obs.dimensions()[1];
  const Layout lp(in, h1, h2, n_actions), lv(in, h1, h2, 1);
  if (static_cast<int64_t>(pol.element_count()) != lp.size ||
      (with_value && static_cast<int64_t>(val.element_count()) != lv.size))
    return ffi::Error::InvalidArgument("parameter vectors do not fit the layout");
  float* p = into(pol_out, pol, lp.size);
  float* pm = into(pol_m_out, pol_m, lp.size);
  float* pv = into(pol_v_out, pol_v, lp.size);
  const int64_t nv = with_value ? lv.size : 0;
  float* q = into(val_out, val, nv);
  float* qm = into(val_m_out, val_m, nv);
  float* qv = into(val_v_out, val_v, nv);
  int32_t count_pi = counts.typed_data()[0], count_v = counts.typed_data()[1];
  Pass sp(lp), sv(lv);
  std::vector<float> prob(n_actions);
  double sums[4] = {0, 0, 0, 0};
  const int32_t n = length.typed_data()[0];
  for (int32_t k = 0; k < n; ++k) {
    const int32_t t = order.typed_data()[k];
    const float* x = obs.typed_data() + t * in;
    forward(lp, p, x, sp);
    if (with_value) forward(lv, q, x, sv);
    const float delta = returns.typed_data()[t] - (with_value ? sv.y[0] : 0.0f);
    float mx = sp.y[0];
    for (int64_t a = 1; a < n_actions; ++a) mx = std::fmax(mx, sp.y[a]);
    float z = 0.0f;
    for (int64_t a = 0; a < n_actions; ++a) z += std::exp(sp.y[a] - mx);
    const int32_t act = actions.typed_data()[t];
    const float logp = sp.y[act] - mx - std::log(z);
    const float coef = weights.typed_data()[t] * delta;  // d(-coef logp)/dlogits = coef (p - 1_a)
    for (int64_t a = 0; a < n_actions; ++a)
      sp.dy[a] = coef * (std::exp(sp.y[a] - mx) / z - (a == act ? 1.0f : 0.0f));
    const float n_pi = backward(lp, p, x, sp);
    adam_at(lr_pi, b1, b2, eps, ++count_pi).apply(lp, p, pm, pv, x, sp);
    sums[0] += -coef * logp;
    sums[2] += std::sqrt(n_pi);
    if (with_value) {
      sv.dy[0] = -delta;  // d(0.5 (G - v)^2)/dv
      const float n_v = backward(lv, q, x, sv);
      adam_at(lr_v, b1, b2, eps, ++count_v).apply(lv, q, qm, qv, x, sv);
      sums[1] += 0.5f * delta * delta;
      sums[3] += std::sqrt(n_v);
    }
  }
  counts_out->typed_data()[0] = count_pi;
  counts_out->typed_data()[1] = count_v;
  for (int i = 0; i < 4; ++i) stats->typed_data()[i] = static_cast<float>(sums[i]);
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(BcrlReinforceEpisode, EpisodeImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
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
                                  .Attr<int64_t>("n_actions")
                                  .Attr<int64_t>("with_value")
                                  .Attr<float>("lr_pi")
                                  .Attr<float>("lr_v")
                                  .Attr<float>("b1")
                                  .Attr<float>("b2")
                                  .Attr<float>("eps"));
