/* The control laws the firmware offers: the one list every image expands, as an X-macro.
 *
 *   LFJC_CONTROLLER_LIST(X) calls X(name, NAME) once per law, in table order, for the
 *   generated lfjc_<name>.h (lfjc_<name>_init/_step/_init_p/_step_p, LFJC_<NAME>_NDIAG,
 *   LFJC_<NAME>_NP, LFJC_<NAME>_P_DEFAULT, ...).
 *
 * Expanded into: the controller table and the state union of controllers.c (the host
 * harness and the STM32F4 image), the largest diagnostic row and gain vector
 * (CTRL_NDIAG_LARGEST, CTRL_NP_LARGEST in controllers.h), the STM32F4 image's hello frame
 * (the laws it reports) and the generated sources its Makefile compiles (which reads the
 * X(...) lines below). The names are those of lfjc.derive.CONTROLLERS; lfjc run --daq serial
 * refuses a law the board does not report, and tests/test_stm32.py checks the board's list
 * against lfjc.derive.CONTROLLERS.
 *
 * A law is added here and in the includes below: a law listed without its header, or whose
 * generated files are missing, does not compile. Plain C99, no OS headers. */
#ifndef LFJC_FW_CONTROLLER_LIST_H
#define LFJC_FW_CONTROLLER_LIST_H

#include "lfjc_agdi.h"
#include "lfjc_gdi.h"
#include "lfjc_lqi.h"
#include "lfjc_lqr.h"

/* One law a line, "    X(name, NAME)": the STM32F4 Makefile reads these lines. */
#define LFJC_CONTROLLER_LIST(X) \
    X(agdi, AGDI)               \
    X(gdi, GDI)                 \
    X(lqi, LQI)                 \
    X(lqr, LQR)

#endif
