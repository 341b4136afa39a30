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
/* Name as in the SDK: a task buffer overflowed (in BUFFER_MODE_ERROR_ON_OVERFLOW). */
#define QERR_BUFFER_OVERFLOW 9006
/* The double's own: a task call with a task that is not valid (deleted, never created). */
#define QERR_INVALID_TASK_HANDLE_TD 9007
/* The double's own: an immediate analog write to a channel a running task writes. */
#define QERR_ANALOG_OUTPUT_IN_TASK_TD 9008
#endif
