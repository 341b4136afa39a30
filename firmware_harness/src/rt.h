/* Cyclic-task timing in the style of the Linux RT wiki example: absolute deadlines on
 * CLOCK_MONOTONIC, one small struct for the period state. Also the optional real-time
 * set-up and the stop-signal flag. */
#ifndef LFJC_FW_RT_H
#define LFJC_FW_RT_H

#include <pthread.h>
#include <stddef.h>
#include <time.h>

typedef struct {
    struct timespec next;      /* deadline of the current cycle */
    long long period_ns;
    int paced;                 /* 0: --fast, no sleeping, no deadline accounting */
    long overruns;             /* cycles that finished after the next deadline */
    long consecutive;          /* overruns in a row up to the last cycle (0 after an on-time one) */
    long skipped;              /* periods skipped in all (each overrun skips at least one) */
    long long worst_latency_ns; /* worst wake-up delay past a deadline */
} rt_period;

void rt_period_start(rt_period *p, long long period_ns, int paced);
/* Sleeps until the current deadline (retrying on EINTR unless a stop signal came in);
 * returns the stop signal number, or 0. */
int rt_wait(rt_period *p);
/* Ends a cycle: advances the deadline by one period. If that deadline has already passed
 * (an overrun), the missed periods are skipped instead of caught up: the deadline moves on
 * to the first period boundary still in the future. Returns the number of periods skipped
 * (0: on time). The schedule stays absolute: boundaries are t0 + j period. */
long rt_end_cycle(rt_period *p);
/* Counts one cycle that missed `missed` periods (0 or less: on time) into the overrun
 * statistics, as rt_end_cycle does for the host's clock; a device that paces the loop
 * reports its lost samples through it. Returns the periods skipped (0: on time). */
long rt_count_missed(rt_period *p, long missed);

/* Every catchable signal whose default action ends the process (SIGINT, SIGTERM, SIGHUP,
 * SIGQUIT, SIGUSR2, SIGPIPE, SIGUSR1 unless it reloads gains, SIGALRM, SIGVTALRM, SIGPROF,
 * SIGXCPU, SIGXFSZ) sets a flag (the first one received is kept); the loop's sleep returns
 * early on it. A signal inherited as ignored (nohup) stays ignored. */
int rt_install_signal_handlers(void);
/* The stop flag: 0, a signal number, or RT_SIGNAL_PARENT once the parent rt_watch_parent
 * names is gone (checked on every call: the loop calls it every cycle). */
int rt_stop_signal(void);
#define RT_SIGNAL_PARENT 1000
/* --stop-with-parent PID: stop (as a signal would) when our parent is no longer PID, that
 * is when the process that started the run ended in any way, SIGKILL included, and we were
 * handed to another parent. */
void rt_watch_parent(long pid);
/* SIGUSR1 posts a reload request (installed only when there is something to reload).
 * rt_wait_reload blocks until one arrives (or rt_wake_reload_waiter is called) and is for a
 * thread outside the loop (gains.c's loader): the loop itself never reads a file. */
int rt_install_reload_handler(void);
void rt_wait_reload(void);
void rt_wake_reload_waiter(void);

/* Starts a helper thread at normal time-sharing priority whatever the caller's (the loop
 * thread may be SCHED_FIFO and must preempt it, never the other way round), with every
 * signal blocked in it (stop signals go to the loop thread, whose sleep they cut short). */
int rt_start_helper_thread(pthread_t *t, void *(*fn)(void *), void *arg, size_t stack_bytes);

/* SCHED_FIFO at the given priority plus mlockall, when permitted. Prints one note to
 * stderr when not and carries on. Returns a short description for the run summary. */
const char *rt_enter_realtime(int priority);
/* Touches stack and heap pages before the loop so that it takes no page faults. */
void rt_prefault_stack(void);

long long rt_now_ns(void);

#endif
