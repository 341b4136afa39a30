/* TEST DOUBLE of the Quanser HIL SDK header of the same name. The error numbers here
 * are the double's own; HIL functions return them negated, as the SDK does. */
#ifndef LFJC_HIL_TEST_DOUBLE_QUANSER_ERRORS_H
#define LFJC_HIL_TEST_DOUBLE_QUANSER_ERRORS_H
#define QERR_INJECTED_BY_TEST_DOUBLE 9001
#define QERR_CARD_NOT_OPEN 9002
#define QERR_INVALID_CARD_TYPE 9003
/* Name as in the SDK: hil_watchdog_clear when there was nothing to clear. */
#define QERR_HIL_WATCHDOG_CLEAR 9004
/* The double's own: a write while the watchdog has expired. */
#define QERR_WATCHDOG_EXPIRED_TD 9005
#endif
