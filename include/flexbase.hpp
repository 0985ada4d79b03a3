// flexbase.hpp: a header-only C++17 RAII wrapper of the flexbase C ABI (flexbase.h).
//
// flexbase::Controller owns one FlexbaseController handle (move-only). Construction reads
// files, parses and allocates, and throws flexbase::Error on failure; everything a control
// loop calls (step, step_without_sample, the setters, reset, the accessors) is noexcept,
// allocates nothing and returns the C status. Arrays are raw pointers that must hold the
// controller's dimensions (arm_dof(), target_len(), task_dim()² values): the wrapper passes
// those as the C lengths, so it cannot check a pointer's extent (use the C calls directly
// to pass your own lengths and have them checked).
//
// Threads: as flexbase.h (one Controller per thread; Controllers are independent).
// Units SI; matrices column-major.
#ifndef FLEXBASE_HPP
#define FLEXBASE_HPP

#include <cstddef>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "flexbase.h"

namespace flexbase {

/// A failed construction or set-up call: the C status and its message.
class Error : public std::runtime_error {
 public:
  Error(FlexbaseStatus status, const std::string& message)
      : std::runtime_error(message), status_(status) {}
  /// The C status.
  FlexbaseStatus status() const noexcept { return status_; }

 private:
  FlexbaseStatus status_;
};

/// The library version, "MAJOR.MINOR.PATCH" (the header's: FLEXBASE_VERSION_MAJOR, _MINOR,
/// _PATCH).
inline const char* version() noexcept { return flexbase_version(); }

/// Throws Error unless the library loaded speaks this header's ABI (FLEXBASE_ABI_VERSION,
/// also the number of the shared library's SONAME). Every Controller construction checks it.
inline void check_abi() {
  if (flexbase_abi_version() != FLEXBASE_ABI_VERSION) {
    throw Error(FLEXBASE_STATUS_UNSUPPORTED,
                "flexbase: the library's ABI version is " + std::to_string(flexbase_abi_version()) +
                    ", this header's is " + std::to_string(FLEXBASE_ABI_VERSION) +
                    ": rebuild against the library's header");
  }
}

/// The sending side of a target stream (Controller::target_stream): any thread may send
/// timestamped targets while the controller's loop steps. Move-only; frees the sender.
class TargetStream {
 public:
  TargetStream(TargetStream&& other) noexcept : stream_(other.stream_) { other.stream_ = nullptr; }
  TargetStream& operator=(TargetStream&& other) noexcept {
    std::swap(stream_, other.stream_);
    return *this;
  }
  TargetStream(const TargetStream&) = delete;
  TargetStream& operator=(const TargetStream&) = delete;
  ~TargetStream() { flexbase_target_stream_free(stream_); }

  /// Sends `target` (len values) stamped `time` (s, the sender's monotonic clock).
  /// Thread-safe, allocation-free; FLEXBASE_STATUS_OUT_OF_ORDER for a timestamp not later
  /// than the last one (flexbase_last_error() on this thread says why).
  FlexbaseStatus send(double time, const double* target, std::size_t len) const noexcept {
    return flexbase_target_stream_send(stream_, time, target, len);
  }

 private:
  friend class Controller;
  explicit TargetStream(FlexbaseTargetStream* stream) noexcept : stream_(stream) {}
  FlexbaseTargetStream* stream_ = nullptr;
};

/// The compliance controller behind one C handle.
class Controller {
 public:
  /// From a scenario file's text; `base_dir` resolves its relative model paths ("" = the
  /// current directory). Throws Error.
  static Controller from_scenario(const std::string& toml, const std::string& base_dir = "") {
    FlexbaseController* handle = nullptr;
    const FlexbaseStatus s = flexbase_controller_new_from_scenario(
        toml.c_str(), base_dir.empty() ? nullptr : base_dir.c_str(), &handle);
    return checked(s, handle);
  }

  /// From a scenario file (its directory resolves the model paths). Throws Error.
  static Controller from_scenario_file(const std::string& path) {
    const std::string::size_type slash = path.find_last_of('/');
    const std::string dir = slash == std::string::npos ? std::string(".") : path.substr(0, slash);
    return from_scenario(read_file(path), dir);
  }

  /// From URDF text, overlay TOML text ("" = none) and the `[controller]` table's TOML
  /// text. Throws Error.
  static Controller from_urdf(const std::string& urdf, const std::string& overlay,
                              const std::string& controller_toml) {
    FlexbaseController* handle = nullptr;
    const FlexbaseStatus s = flexbase_controller_new_from_urdf(
        urdf.c_str(), overlay.empty() ? nullptr : overlay.c_str(), controller_toml.c_str(),
        &handle);
    return checked(s, handle);
  }

  /// A file's contents. Throws Error.
  static std::string read_file(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
      throw Error(FLEXBASE_STATUS_INVALID_TEXT, "cannot read `" + path + "`");
    }
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
  }

  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;
  Controller(Controller&& other) noexcept : handle_(std::exchange(other.handle_, nullptr)) {}
  Controller& operator=(Controller&& other) noexcept {
    if (this != &other) {
      flexbase_controller_free(handle_);
      handle_ = std::exchange(other.handle_, nullptr);
    }
    return *this;
  }
  ~Controller() { flexbase_controller_free(handle_); }

  /// Arm joints n: the length of θ, θ̇ and τ.
  std::size_t arm_dof() const noexcept { return flexbase_controller_arm_dof(handle_); }
  /// Base DoF m.
  std::size_t base_dof() const noexcept { return flexbase_controller_base_dof(handle_); }
  /// Task dimension r (K_d, D_d are r×r).
  std::size_t task_dim() const noexcept { return flexbase_controller_task_dim(handle_); }
  /// Target length (3 planar or position, 7 pose).
  std::size_t target_len() const noexcept { return flexbase_controller_target_len(handle_); }

  /// One cycle with a fresh sample: θ, θ̇ (arm_dof() each) in, τ (arm_dof()) out, always
  /// written (never NaN) unless the status names tau_out. `target` null = the stored
  /// target; `base_deflection` only for the ideal variant. Allocation-free.
  FlexbaseStatus step(double dt, const double* theta, const double* theta_dot, double* tau_out,
                      FlexbaseStepInfo* info = nullptr, const double* target = nullptr,
                      const double* base_deflection = nullptr) noexcept {
    const std::size_t n = arm_dof();
    return flexbase_controller_step(handle_, dt, theta, n, theta_dot, n, target,
                                    target ? target_len() : 0, base_deflection,
                                    base_deflection ? base_dof() : 0, tau_out, n, info);
  }

  /// A cycle without a fresh sample (lost or stale): the fault policy's torque in tau_out.
  FlexbaseStatus step_without_sample(double dt, double* tau_out,
                                     FlexbaseStepInfo* info = nullptr) noexcept {
    return flexbase_controller_step_without_sample(handle_, dt, tau_out, arm_dof(), info);
  }

  /// The stored target (target_len() values), blended over blend_time s.
  FlexbaseStatus set_target(const double* target, double blend_time) noexcept {
    return flexbase_controller_set_target(handle_, target, target_len(), blend_time);
  }
  /// K_d, task_dim()² values column-major, blended over blend_time s.
  FlexbaseStatus set_task_stiffness(const double* stiffness, double blend_time) noexcept {
    const std::size_t r = task_dim();
    return flexbase_controller_set_task_stiffness(handle_, stiffness, r * r, blend_time);
  }
  /// D_d, task_dim()² values column-major, blended over blend_time s.
  FlexbaseStatus set_task_damping(const double* damping, double blend_time) noexcept {
    const std::size_t r = task_dim();
    return flexbase_controller_set_task_damping(handle_, damping, r * r, blend_time);
  }
  /// K_n, D_n (arm_dof()² each, column-major) and the posture θ_n (arm_dof()).
  FlexbaseStatus set_nullspace(const double* stiffness, const double* damping,
                               const double* posture, double blend_time) noexcept {
    const std::size_t n = arm_dof();
    return flexbase_controller_set_nullspace(handle_, stiffness, n * n, damping, n * n, posture,
                                             n, blend_time);
  }
  /// The target's rate and (optionally, else null) acceleration, target_len() values each,
  /// for a controller with a feed-forward; held until set again.
  FlexbaseStatus set_target_rate(const double* rate, const double* acceleration = nullptr) noexcept {
    const std::size_t len = target_len();
    return flexbase_controller_set_target_rate(handle_, rate, len, acceleration,
                                               acceleration ? len : 0);
  }
  /// How the null-space term reaches the joints (FLEXBASE_NULL_SPACE_PROJECTION_*) and the
  /// projector's regularisation threshold, a singular-value ratio in (0, 1).
  FlexbaseStatus set_nullspace_projection(FlexbaseNullSpaceProjection projection,
                                          double singular_value_threshold = 0.01) noexcept {
    return flexbase_controller_set_nullspace_projection(
        handle_, static_cast<std::uint32_t>(projection), singular_value_threshold);
  }
  /// Forgets warm start, rate-limit history and fault history; finishes blends at their
  /// goals.
  FlexbaseStatus reset() noexcept { return flexbase_controller_reset(handle_); }
  /// Takes over the arm at θ (arm_dof()): resets, stores the target at rest when none is
  /// stored, seeds the fault policy with the law at θ, and takes previous_command
  /// (arm_dof(), in the torque-output convention; null: zeros) as the last command sent.
  /// Allocation-free: for on_activate and the first cycle of a libfranka callback.
  FlexbaseStatus activate(const double* theta, const double* previous_command = nullptr) noexcept {
    const std::size_t n = arm_dof();
    return flexbase_controller_activate(handle_, theta, n, previous_command,
                                        previous_command ? n : 0);
  }
  /// Stores the target that holds the arm where it is at rest at θ (arm_dof());
  /// allocation-free, resets the dynamic state.
  FlexbaseStatus set_target_at_rest(const double* theta) noexcept {
    return flexbase_controller_set_target_at_rest(handle_, theta, arm_dof());
  }
  /// The firmware's own fixed-base gravity (arm_dof(); N·m) for the next step only: with
  /// torque_output = without_fixed_base_gravity the two cancel exactly.
  FlexbaseStatus set_fixed_base_gravity(const double* gravity) noexcept {
    return flexbase_controller_set_fixed_base_gravity(handle_, gravity, arm_dof());
  }

  /// One vector of the last step's output (FLEXBASE_OUTPUT_VECTOR_*: the torque parts,
  /// x̄_b, the task error, the tool pose at the estimate) into `out`, of `len` values (the
  /// vector's length, see flexbase.h).
  FlexbaseStatus output(FlexbaseOutputVector which, double* out, std::size_t len) noexcept {
    return flexbase_controller_output(handle_, static_cast<std::uint32_t>(which), out, len);
  }
  /// The stop path (also on a poisoned handle, after FLEXBASE_STATUS_PANIC): each call one
  /// command of a 0.5 s ramp from the last torque written to the last good gravity
  /// compensation, within the rate limit; command it until the robot's own stop took over.
  FlexbaseStatus stop_step(double dt, double* tau_out) noexcept {
    return flexbase_controller_stop_step(handle_, dt, tau_out, arm_dof());
  }
  /// The name of arm joint `index` in the order of θ (nullptr out of range).
  const char* joint_name(std::size_t index) const noexcept {
    return flexbase_controller_joint_name(handle_, index);
  }
  /// The base deflection of the last step's law (base_dof() values).
  FlexbaseStatus base_estimate(double* out) noexcept {
    return flexbase_controller_base_estimate(handle_, out, base_dof());
  }
  /// The scenario's target signal at t (s), target_len() values (scenario handles only).
  FlexbaseStatus scenario_target(double t, double* out) noexcept {
    return flexbase_controller_scenario_target(handle_, t, out, target_len());
  }

  /// The zero-error target at θ with zero base deflection (set-up; allocates). Throws Error.
  std::vector<double> target_at(const std::vector<double>& theta) {
    std::vector<double> out(target_len());
    check(flexbase_controller_target_at(handle_, theta.data(), theta.size(), out.data(),
                                        out.size()));
    return out;
  }
  /// The target that holds the arm where it is at rest: the tool pose at the estimated base
  /// deflection (set-up: allocates; activate() stores it without allocating). Throws Error.
  std::vector<double> target_at_rest(const std::vector<double>& theta) {
    std::vector<double> out(target_len());
    check(flexbase_controller_target_at_rest(handle_, theta.data(), theta.size(), out.data(),
                                             out.size()));
    return out;
  }
  /// The scenario's initial (q0, q̇0), base first (set-up; allocates). Throws Error.
  std::pair<std::vector<double>, std::vector<double>> scenario_initial_state() {
    const std::size_t nv = base_dof() + arm_dof();
    std::vector<double> q(nv), q_dot(nv);
    check(flexbase_controller_scenario_initial_state(handle_, q.data(), nv, q_dot.data(), nv));
    return {std::move(q), std::move(q_dot)};
  }

  /// Starts streaming targets (set-up: allocates): the reference follows the samples with
  /// the filter's natural frequency (rad/s) and the per-coordinate bounds (target_len()
  /// values each), stale after `stale_after` s. Throws Error.
  TargetStream target_stream(double natural_frequency, const std::vector<double>& max_velocity,
                             const std::vector<double>& max_acceleration,
                             double stale_after = 0.2) {
    if (max_velocity.size() != max_acceleration.size()) {
      throw Error(FLEXBASE_STATUS_WRONG_LENGTH, "max_velocity and max_acceleration differ in length");
    }
    FlexbaseTargetStream* stream = nullptr;
    check(flexbase_controller_target_stream(handle_, natural_frequency, max_velocity.data(),
                                            max_acceleration.data(), max_velocity.size(),
                                            stale_after, &stream));
    return TargetStream(stream);
  }
  /// The stream's status after the last step (FLEXBASE_STATUS_UNSUPPORTED when not
  /// streaming).
  FlexbaseStatus stream_status(FlexbaseStreamStatus* out) noexcept {
    return flexbase_controller_stream_status(handle_, out);
  }

  /// The last error message of this controller ("" after a successful call).
  const char* last_error() const noexcept { return flexbase_controller_last_error(handle_); }
  /// The C handle (still owned by this object).
  FlexbaseController* get() noexcept { return handle_; }

 private:
  explicit Controller(FlexbaseController* handle) noexcept : handle_(handle) {}

  static Controller checked(FlexbaseStatus s, FlexbaseController* handle) {
    if (flexbase_abi_version() != FLEXBASE_ABI_VERSION) {
      flexbase_controller_free(handle);
      check_abi();
    }
    if (s != FLEXBASE_STATUS_OK || handle == nullptr) {
      throw Error(s, flexbase_last_error());
    }
    return Controller(handle);
  }

  void check(FlexbaseStatus s) const {
    if (s != FLEXBASE_STATUS_OK) {
      throw Error(s, last_error());
    }
  }

  FlexbaseController* handle_ = nullptr;
};

}  // namespace flexbase

#endif  // FLEXBASE_HPP
