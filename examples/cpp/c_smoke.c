/* The C ABI from plain C (C11, -Wall -Wextra -Werror -pedantic): flexbase.h compiles as C,
 * the shared and the static library link, and the basic contract holds: a bad scenario is
 * refused with a message naming the key, a good one steps, a NaN sample gets the fault
 * policy's finite torque, a null handle is refused. Exits 1 on a failed check.
 * Usage: c_smoke SCENARIO_DIR (the repository's scenarios/). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "flexbase.h"

static int failures = 0;

static void check(int ok, const char *what) {
  if (!ok) {
    fprintf(stderr, "c_smoke: FAILED: %s\n", what);
    failures++;
  }
}

int main(int argc, char **argv) {
  (void)argc;
  (void)argv;
  const char *bad =
      "name = \"bad\"\n[model]\nbuiltin = \"paper\"\n[controller]\n"
      "stiffness = [100.0, 100.0]\ndamping = [20.0, 20.0, 10.0]\n";
  const char *good =
      "name = \"c_smoke\"\n[model]\nbuiltin = \"paper\"\n[controller]\n"
      "stiffness = [100.0, 100.0, 50.0]\ndamping = [20.0, 20.0, 10.0]\n"
      "[initial]\ntheta = [-0.493617, 1.739343, 1.895866]\n";
  FlexbaseController *c = NULL;
  printf("flexbase %s\n", flexbase_version());

  check(flexbase_controller_new_from_scenario(bad, NULL, &c) == FLEXBASE_STATUS_INVALID_CONFIG,
        "a 2-entry stiffness is refused");
  check(c == NULL, "no handle on failure");
  check(strstr(flexbase_last_error(), "controller.stiffness") != NULL,
        "the message names controller.stiffness");
  printf("refused as expected: %s\n", flexbase_last_error());

  check(flexbase_controller_new_from_scenario(good, NULL, &c) == FLEXBASE_STATUS_OK && c != NULL,
        "the paper scenario makes a controller");
  if (c == NULL) return 1;
  check(flexbase_controller_arm_dof(c) == 3 && flexbase_controller_base_dof(c) == 1 &&
            flexbase_controller_target_len(c) == 3,
        "dimensions 3, 1, 3");
  double theta[3] = {-0.493617, 1.739343, 1.895866}, theta_dot[3] = {0, 0, 0}, tau[3];
  FlexbaseStepInfo info;
  FlexbaseStatus s = flexbase_controller_step(c, 1e-3, theta, 3, theta_dot, 3, NULL, 0, NULL, 0,
                                              tau, 3, &info);
  check(s == FLEXBASE_STATUS_OK, "a good step");
  printf("tau = %.6f %.6f %.6f N*m\n", tau[0], tau[1], tau[2]);
  theta[1] = NAN;
  s = flexbase_controller_step(c, 1e-3, theta, 3, theta_dot, 3, NULL, 0, NULL, 0, tau, 3, &info);
  check(s == FLEXBASE_STATUS_NON_FINITE_INPUT, "a NaN sample is reported");
  check(info.fault_action == FLEXBASE_FAULT_ACTION_HOLD, "the default policy holds");
  check(isfinite(tau[0]) && isfinite(tau[1]) && isfinite(tau[2]), "the held torque is finite");
  check(flexbase_controller_step(c, 1e-3, theta, 2, theta_dot, 3, NULL, 0, NULL, 0, tau, 3,
                                 &info) == FLEXBASE_STATUS_WRONG_LENGTH,
        "a 2-entry theta is refused");
  check(strstr(flexbase_controller_last_error(c), "theta") != NULL, "the message names theta");
  check(flexbase_controller_step(NULL, 1e-3, theta, 3, theta_dot, 3, NULL, 0, NULL, 0, tau, 3,
                                 &info) == FLEXBASE_STATUS_NULL_POINTER,
        "a null handle is refused");
  flexbase_controller_free(c);
  flexbase_controller_free(NULL);
  if (failures) return 1;
  printf("C ABI smoke test passed\n");
  return 0;
}
