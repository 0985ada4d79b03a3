// Step latency of the flexbase controller through its C ABI (flexbase.hpp ->
// flexbase_controller_step in libflexbase_ffi.so), per call, over 10^6 calls after 10^4
// warm-up calls, on two systems:
//   bench_6p7: models/bench_6p7.urdf + overlay, pose task, N = 5 (made with from_urdf);
//   panda_6dof: scenarios/panda6_reach_proposed.toml (Panda on its 6-DoF base, 2 kg payload,
//               pose task, N = 5; made with from_scenario_file).
// The states cycle through 1000 precomputed samples θ_k = θ0 + 0.01 sin(0.001 k (i + 1)),
// θ̇_k = 0.1 cos(0.001 k (i + 1)) (rad, rad/s; joint i), the target is the zero-error one at
// θ0. Each call is timed with clock_gettime(CLOCK_MONOTONIC) (~20 ns of the figure is the
// clock itself). The Rust side, the same controllers and samples through the Rust API, is
// crates/flexbase-ffi/benches/step_latency.rs; the overhead of the C ABI is the difference
// of the medians (docs/realtime.md and docs/cpp.md record both).
//
// Usage: bench_step [--calls N] [--repo DIR]. Prints one line per system:
//   <system>: median … p99 … p99.9 … max … ns (N calls)
//
// Measured (2026-12-16, three alternating runs with the Rust side on this shared 2-core VM;
// docs/realtime.md has the whole table), median / p99 ns:
//   bench_6p7   C ABI 3,687-3,807 / 4,598-4,839   Rust 3,667-3,818 / 4,689-4,859
//   panda_6dof  C ABI 3,767-3,827 / 4,809-4,979   Rust 3,696-3,877 / 4,689-4,989
// Overhead of the C ABI on the median: -2.8 % to +3.5 % run by run (goal <= 5 %); p99.9 and
// max (15 us-0.7 ms, 9-56 ms on both sides) are this non-RT VM's preemptions.

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "flexbase.hpp"

namespace {

std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

struct Samples {
  std::vector<double> theta, theta_dot;  // 1000 × n, row k at k·n
};

Samples make_samples(const std::vector<double>& theta0) {
  const std::size_t n = theta0.size();
  Samples s;
  s.theta.resize(1000 * n);
  s.theta_dot.resize(1000 * n);
  for (std::size_t k = 0; k < 1000; ++k) {
    for (std::size_t i = 0; i < n; ++i) {
      const double phase = 0.001 * static_cast<double>(k) * static_cast<double>(i + 1);
      s.theta[k * n + i] = theta0[i] + 0.01 * std::sin(phase);
      s.theta_dot[k * n + i] = 0.1 * std::cos(phase);
    }
  }
  return s;
}

int bench(const char* name, flexbase::Controller& c, const std::vector<double>& theta0,
          long calls) {
  const std::size_t n = c.arm_dof();
  const Samples s = make_samples(theta0);
  const std::vector<double> target = c.target_at(theta0);
  if (c.set_target(target.data(), 0.0) != FLEXBASE_STATUS_OK) {
    std::fprintf(stderr, "%s: set_target: %s\n", name, c.last_error());
    return 1;
  }
  std::vector<double> tau(n);
  std::vector<std::int64_t> ns(static_cast<std::size_t>(calls));
  FlexbaseStepInfo info{};
  for (long k = 0; k < 10000; ++k) {
    const std::size_t row = static_cast<std::size_t>(k % 1000) * n;
    c.step(1e-3, &s.theta[row], &s.theta_dot[row], tau.data(), &info);
  }
  int failures = 0;
  for (long k = 0; k < calls; ++k) {
    const std::size_t row = static_cast<std::size_t>(k % 1000) * n;
    const std::int64_t t0 = now_ns();
    const FlexbaseStatus st = c.step(1e-3, &s.theta[row], &s.theta_dot[row], tau.data(), &info);
    const std::int64_t t1 = now_ns();
    ns[static_cast<std::size_t>(k)] = t1 - t0;
    failures += st != FLEXBASE_STATUS_OK;
  }
  if (failures) {
    std::fprintf(stderr, "%s: %d steps failed: %s\n", name, failures, c.last_error());
    return 1;
  }
  std::sort(ns.begin(), ns.end());
  const auto at = [&](double p) {
    return ns[std::min(ns.size() - 1, static_cast<std::size_t>(p * static_cast<double>(ns.size())))];
  };
  std::printf("%s: median %lld p99 %lld p99.9 %lld max %lld ns (%ld calls, C ABI)\n", name,
              static_cast<long long>(at(0.5)), static_cast<long long>(at(0.99)),
              static_cast<long long>(at(0.999)), static_cast<long long>(ns.back()), calls);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  long calls = 1000000;
  std::string repo = FLEXBASE_SOURCE_DIR;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--calls") {
      calls = std::atol(argv[i + 1]);
    } else if (flag == "--repo") {
      repo = argv[i + 1];
    } else {
      std::fprintf(stderr, "usage: bench_step [--calls N] [--repo DIR]\n");
      return 2;
    }
  }
  if (calls <= 0 || argc % 2 == 0) {
    std::fprintf(stderr, "usage: bench_step [--calls N] [--repo DIR]\n");
    return 2;
  }
  try {
    using flexbase::Controller;
    Controller bench_6p7 = Controller::from_urdf(
        Controller::read_file(repo + "/models/bench_6p7.urdf"),
        Controller::read_file(repo + "/models/bench_6p7.overlay.toml"),
        "task = \"pose\"\n"
        "stiffness = [1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0]\n"
        "damping = [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]\n"
        "iterations = 5\n");
    Controller panda =
        Controller::from_scenario_file(repo + "/scenarios/panda6_reach_proposed.toml");
    const std::vector<double> bench_theta0 = {0.3, 0.7, 0.1, -1.1, -0.2, 0.8, 0.4};
    const std::vector<double> panda_theta0 = {0.0, -0.7853981633974483, 0.0, -2.356194490192345,
                                              0.0, 1.5707963267948966, 0.7853981633974483};
    int rc = bench("bench_6p7", bench_6p7, bench_theta0, calls);
    rc |= bench("panda_6dof", panda, panda_theta0, calls);
    return rc;
  } catch (const flexbase::Error& e) {
    std::fprintf(stderr, "flexbase: %s\n", e.what());
    return 2;
  }
}
