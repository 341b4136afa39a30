#define _POSIX_C_SOURCE 200809L
#include "rt.h"

#include <errno.h>
#include <sched.h>
#include <semaphore.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#define NS_PER_S 1000000000LL

static volatile sig_atomic_t stop_signal;

/* The first stop signal is the one reported; later ones (a forwarded copy of a Ctrl-C
 * the whole process group already got, an impatient second Ctrl-C) change nothing. */
static void on_stop_signal(int sig)
{
    if (stop_signal == 0)
        stop_signal = sig;
}

int rt_install_signal_handlers(void)
{
    /* Every catchable signal whose default action ends the process is a stop: the run
     * ends at the next cycle with 0 V and a complete log, whichever of them arrives. */
    static const int sigs[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR2, SIGPIPE, SIGUSR1,
                               SIGALRM, SIGVTALRM, SIGPROF, SIGXCPU, SIGXFSZ};
    const int nsigs = (int)(sizeof sigs / sizeof sigs[0]);
    struct sigaction sa;
    int i;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_stop_signal;
    /* Each stop signal is blocked while the handler runs for another, so the first one
     * set is the one kept. SA_RESTART: a signal during the stop (writing the log, the
     * summary, stderr) does not turn a system call into EINTR. clock_nanosleep is never
     * restarted whatever the flag says, so the loop's sleep still ends at once. */
    sigemptyset(&sa.sa_mask);
    for (i = 0; i < nsigs; i++)
        sigaddset(&sa.sa_mask, sigs[i]);
    sa.sa_flags = SA_RESTART;
    for (i = 0; i < nsigs; i++) {
        struct sigaction old;
        /* A signal ignored by whoever started us stays ignored (nohup, a background job
         * of a non-interactive shell): that is what they asked for. */
        if (sigaction(sigs[i], NULL, &old) != 0)
            return -1;
        if (old.sa_handler != SIG_IGN && sigaction(sigs[i], &sa, NULL) != 0)
            return -1;
    }
    return 0;
}

static long watched_parent;

void rt_watch_parent(long pid)
{
    watched_parent = pid;
}

int rt_stop_signal(void)
{
    if (stop_signal == 0 && watched_parent > 0 && (long)getppid() != watched_parent)
        stop_signal = RT_SIGNAL_PARENT;
    return (int)stop_signal;
}

static sem_t reload_sem;

/* sem_post is async-signal-safe: the handler only wakes the loader thread. */
static void on_reload_signal(int sig)
{
    (void)sig;
    (void)sem_post(&reload_sem);
}

int rt_install_reload_handler(void)
{
    struct sigaction sa;
    if (sem_init(&reload_sem, 0, 0) != 0)
        return -1;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_reload_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    return sigaction(SIGUSR1, &sa, NULL);
}

void rt_wait_reload(void)
{
    while (sem_wait(&reload_sem) != 0 && errno == EINTR)
        ;
}

void rt_wake_reload_waiter(void)
{
    (void)sem_post(&reload_sem);
}

int rt_start_helper_thread(pthread_t *t, void *(*fn)(void *), void *arg, size_t stack_bytes)
{
    pthread_attr_t attr;
    struct sched_param sp;
    sigset_t all, old;
    int rc;
    if (pthread_attr_init(&attr) != 0)
        return -1;
    memset(&sp, 0, sizeof sp);
    pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
    pthread_attr_setschedpolicy(&attr, SCHED_OTHER);
    pthread_attr_setschedparam(&attr, &sp);
    pthread_attr_setstacksize(&attr, stack_bytes);
    sigfillset(&all);
    pthread_sigmask(SIG_BLOCK, &all, &old);
    rc = pthread_create(t, &attr, fn, arg);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    pthread_attr_destroy(&attr);
    return rc == 0 ? 0 : -1;
}

static long long ts_ns(const struct timespec *t)
{
    return (long long)t->tv_sec * NS_PER_S + t->tv_nsec;
}

long long rt_now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return ts_ns(&t);
}

static void ts_add_ns(struct timespec *t, long long ns)
{
    long long total = (long long)t->tv_nsec + ns;
    t->tv_sec += (time_t)(total / NS_PER_S);
    t->tv_nsec = (long)(total % NS_PER_S);
}

void rt_period_start(rt_period *p, long long period_ns, int paced)
{
    clock_gettime(CLOCK_MONOTONIC, &p->next);
    p->period_ns = period_ns;
    p->paced = paced;
    p->overruns = 0;
    p->consecutive = 0;
    p->skipped = 0;
    p->worst_latency_ns = 0;
}

int rt_wait(rt_period *p)
{
    struct timespec now;
    long long late;
    if (!p->paced)
        return rt_stop_signal();
    for (;;) {
        int r;
        if (rt_stop_signal() != 0)
            return rt_stop_signal();
        r = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &p->next, NULL);
        if (r == 0)
            break;
        if (r != EINTR)
            break; /* cannot happen with a valid absolute time; do not spin */
    }
    clock_gettime(CLOCK_MONOTONIC, &now);
    late = ts_ns(&now) - ts_ns(&p->next);
    if (late > p->worst_latency_ns)
        p->worst_latency_ns = late;
    return rt_stop_signal();
}

long rt_count_missed(rt_period *p, long missed)
{
    if (missed <= 0) {
        p->consecutive = 0;
        return 0;
    }
    p->overruns++;
    p->consecutive++;
    p->skipped += missed;
    return missed;
}

long rt_end_cycle(rt_period *p)
{
    struct timespec now;
    long long behind;
    long missed;
    ts_add_ns(&p->next, p->period_ns);
    if (!p->paced)
        return 0;
    clock_gettime(CLOCK_MONOTONIC, &now);
    behind = ts_ns(&now) - ts_ns(&p->next);
    if (behind <= 0)
        return rt_count_missed(p, 0);
    /* The boundaries next, next + period, ... up to now are gone: skip them. */
    missed = (long)(behind / p->period_ns) + 1;
    ts_add_ns(&p->next, (long long)missed * p->period_ns);
    return rt_count_missed(p, missed);
}

const char *rt_enter_realtime(int priority)
{
    struct sched_param sp;
    int lock_err = 0, fifo_err = 0;
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
        lock_err = errno;
    memset(&sp, 0, sizeof sp);
    sp.sched_priority = priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
        fifo_err = errno;
    if (lock_err == 0 && fifo_err == 0)
        return "SCHED_FIFO+mlockall";
    fprintf(stderr,
            "lfjc_fw: note: real-time set-up not permitted (SCHED_FIFO: %s; mlockall: %s); "
            "continuing with what was granted\n",
            fifo_err ? strerror(fifo_err) : "ok", lock_err ? strerror(lock_err) : "ok");
    if (fifo_err == 0)
        return "SCHED_FIFO";
    if (lock_err == 0)
        return "mlockall";
    return "none";
}

void rt_prefault_stack(void)
{
    volatile unsigned char stack[64 * 1024];
    size_t i;
    for (i = 0; i < sizeof stack; i += 1024)
        stack[i] = 0;
}
