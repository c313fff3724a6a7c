// pinocchio's C++ on the same URDF as armbus' criterion bench: CRBA + non-linear effects + frame
// Jacobian + classical acceleration of the tip (the four calls the Eq 20 step needs), median of
// batches, ns per call. Built and run by bench/pinocchio/run.sh. With `--calls N`, the four calls
// N times over the same states and nothing timed, for bench/pinocchio/instructions.sh to count
// the instructions under callgrind.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

namespace pin = pinocchio;

template <class F> double median_ns(F&& f, int batch, int batches) {
  std::vector<double> t;
  for (int b = 0; b < batches; ++b) {
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < batch; ++i) f(i);
    auto t1 = std::chrono::steady_clock::now();
    t.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / batch);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s URDF TIP_FRAME [--four-only | --calls N]\n", argv[0]);
    return 2;
  }
  const bool four_only = argc > 3 && std::string(argv[3]) == "--four-only";
  long calls = -1;
  if (argc > 3 && std::string(argv[3]) == "--calls") {
    char* end = nullptr;
    calls = argc > 4 ? std::strtol(argv[4], &end, 10) : -1;
    if (calls < 0 || end == argv[4] || *end != '\0') {
      std::fprintf(stderr, "--calls: not a count: %s\n", argc > 4 ? argv[4] : "(none)");
      return 2;
    }
  }
  pin::Model model;
  pin::urdf::buildModel(argv[1], model);
  pin::Data data(model);
  const auto fid = model.getFrameId(argv[2]);
  std::mt19937 rng(20261213);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::VectorXd> qs, vs;
  for (int k = 0; k < 64; ++k) {
    Eigen::VectorXd q(model.nq), v(model.nv);
    for (int i = 0; i < model.nq; ++i) q[i] = (i == 3) ? 1.2 + 0.3 * u(rng) : u(rng);
    for (int i = 0; i < model.nv; ++i) v[i] = u(rng);
    qs.push_back(q);
    vs.push_back(v);
  }
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(model.nv);
  pin::Data::Matrix6x J(6, model.nv);
  J.setZero();
  double sink = 0.0;
  auto four = [&](int i) {
    const auto& q = qs[i & 63];
    const auto& v = vs[i & 63];
    pin::crba(model, data, q, pin::Convention::WORLD);
    pin::nonLinearEffects(model, data, q, v);
    pin::computeFrameJacobian(model, data, q, fid, pin::LOCAL_WORLD_ALIGNED, J);
    pin::forwardKinematics(model, data, q, v, zero);
    auto a = pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED);
    sink += data.M(0, 0) + data.nle[0] + J(0, 0) + a.linear()[0];
  };
  auto crba = [&](int i) { pin::crba(model, data, qs[i & 63], pin::Convention::WORLD); sink += data.M(0, 0); };
  auto nle = [&](int i) { pin::nonLinearEffects(model, data, qs[i & 63], vs[i & 63]); sink += data.nle[0]; };
  auto jac = [&](int i) {
    pin::computeFrameJacobian(model, data, qs[i & 63], fid, pin::LOCAL_WORLD_ALIGNED, J);
    sink += J(0, 0);
  };
  auto acc = [&](int i) {
    pin::forwardKinematics(model, data, qs[i & 63], vs[i & 63], zero);
    sink += pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear()[0];
  };
  if (calls >= 0) {  // a count for callgrind: no warm-up, no clock
    for (long i = 0; i < calls; ++i) four(static_cast<int>(i & 63));
    std::printf("{\"calls\": %ld, \"sink\": %g}\n", calls, sink);
    return 0;
  }
  for (int i = 0; i < 200000; ++i) four(i);  // warm up
  const int batch = 20000, batches = 51;
  if (four_only) {  // one round of the paired comparison in run.sh
    std::printf("{\"four_calls_ns\": %.1f, \"sink\": %g}\n", median_ns(four, batch, batches), sink);
    return 0;
  }
  std::printf("{\"pinocchio\": \"%s\", \"four_calls_ns\": %.1f, \"crba_ns\": %.1f, \"nle_ns\": %.1f, "
              "\"frame_jacobian_ns\": %.1f, \"classical_acceleration_ns\": %.1f, \"sink\": %g}\n",
              PINOCCHIO_VERSION, median_ns(four, batch, batches), median_ns(crba, batch, batches),
              median_ns(nle, batch, batches), median_ns(jac, batch, batches), median_ns(acc, batch, batches),
              sink);
  return 0;
}
