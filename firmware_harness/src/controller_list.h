/* The control laws the firmware offers: the one list every image expands, as an X-macro.
 *
 *   LFJC_CONTROLLER_LIST(X) calls X(name, NAME) once per law, in name order, for the
 *   generated lfjc_<name>.h (lfjc_<name>_init/_step/_init_p/_step_p, LFJC_<NAME>_NDIAG,
 *   LFJC_<NAME>_NP, LFJC_<NAME>_P_DEFAULT, ...).
 *
 * The list is generated: lfjc_laws.h (LFJC_LAWS, written by `lfjc codegen` from
 * lfjc.derive.CONTROLLERS), so a law added in Python reaches the C targets without an edit
 * here. Expanded into: the controller table and the state union of controllers.c (the host
 * harness and the STM32F4 image), the largest diagnostic row and gain vector
 * (CTRL_NDIAG_LARGEST, CTRL_NP_LARGEST in controllers.h), the STM32F4 image's hello frame
 * (the laws it reports); the STM32F4 and PIL Makefiles read lfjc_laws.h's X(...) lines for
 * the sources they compile. lfjc run --daq serial refuses a law the board does not report,
 * and tests/test_stm32.py checks the board's list against lfjc.derive.CONTROLLERS.
 * Plain C99, no OS headers. */
#ifndef LFJC_FW_CONTROLLER_LIST_H
#define LFJC_FW_CONTROLLER_LIST_H

#include "lfjc_laws.h"

#define LFJC_CONTROLLER_LIST(X) LFJC_LAWS(X)

#endif
