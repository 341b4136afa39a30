/* Fatal signals (SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL, SIGTRAP, SIGSYS): one best-effort 0 V write through the
 * backend's emergency_zero, then the signal's default action (core, exit by the signal).
 * A write that hangs (a lock held by the crashed code) is ended by alarm(1). Whatever
 * this cannot stop, the board watchdog's 0 V expiration state does. */
#ifndef LFJC_FW_FATAL_H
#define LFJC_FW_FATAL_H

#include "daq.h"

/* Installs the handlers (once) and points them at this device; NULL ops/handle (or a
 * backend without emergency_zero) disarms the write but keeps the default action. */
int fatal_arm(const daq_ops *ops, daq_handle *h);

#endif
