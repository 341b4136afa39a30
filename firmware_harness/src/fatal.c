#define _XOPEN_SOURCE 700
#include "fatal.h"

#include <signal.h>
#include <string.h>
#include <unistd.h>

static const daq_ops *volatile fatal_ops;
static daq_handle *volatile fatal_handle;
static volatile sig_atomic_t in_fatal;
/* Its own stack, so that a stack overflow can still run the handler. */
static char alt_stack[64 * 1024];

static void on_fatal(int sig)
{
    if (!in_fatal) {
        in_fatal = 1;
        signal(SIGALRM, SIG_DFL); /* a stop signal otherwise (rt.c); here it must end us */
        alarm(1); /* SIGALRM's default action ends a write that never returns */
        if (fatal_ops != NULL && fatal_ops->emergency_zero != NULL)
            fatal_ops->emergency_zero(fatal_handle);
    }
    signal(sig, SIG_DFL);
    raise(sig); /* delivered on return: the default action, as without the handler */
}

int fatal_arm(const daq_ops *ops, daq_handle *h)
{
    static int installed;
    static const int sigs[] = {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL, SIGTRAP, SIGSYS};
    int i;
    fatal_ops = ops;
    fatal_handle = h;
    if (!installed) {
        struct sigaction sa;
        stack_t st;
        memset(&st, 0, sizeof st);
        st.ss_sp = alt_stack;
        st.ss_size = sizeof alt_stack;
        if (sigaltstack(&st, NULL) != 0)
            return -1;
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = on_fatal;
        sigemptyset(&sa.sa_mask);
        sa.sa_flags = SA_ONSTACK;
        for (i = 0; i < (int)(sizeof sigs / sizeof sigs[0]); i++)
            if (sigaction(sigs[i], &sa, NULL) != 0)
                return -1;
        installed = 1;
    }
    return 0;
}
