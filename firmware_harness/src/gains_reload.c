/* The SIGUSR1 gains reload outside the loop thread (gains_reload.h). Apart from gains.c, the
 * parser, which the fuzzers build without the real-time layer. */
#define _GNU_SOURCE /* pthread_timedjoin_np */
#include "gains_reload.h"

#include <stdio.h>
#include <string.h>
#include <time.h>

#include "rt.h"

static void *reloader_main(void *arg)
{
    gains_reloader *r = arg;
    for (;;) {
        lfjc_real p[CTRL_MAX_NP];
        char err[sizeof r->err];
        rt_wait_reload();
        if (__atomic_load_n(&r->stopping, __ATOMIC_ACQUIRE))
            break;
        if (gains_load(r->path, r->ctrl, p, err, sizeof err) != 0) {
            memcpy(r->err, err, sizeof err);
            __atomic_fetch_add(&r->errors, 1, __ATOMIC_ACQ_REL);
            continue;
        }
        pthread_mutex_lock(&r->lock);
        memcpy(r->slot, p, (size_t)r->ctrl->np * sizeof p[0]);
        __atomic_store_n(&r->full, 1, __ATOMIC_RELEASE);
        pthread_mutex_unlock(&r->lock);
    }
    return NULL;
}

int gains_reloader_start(gains_reloader *r, const char *path, const ctrl_adapter *ctrl)
{
    memset(r, 0, sizeof *r);
    r->path = path;
    r->ctrl = ctrl;
    if (pthread_mutex_init(&r->lock, NULL) != 0)
        return -1;
    if (rt_install_reload_handler() != 0)
        return -1;
    if (rt_start_helper_thread(&r->thread, reloader_main, r, 256 * 1024) != 0)
        return -1;
    r->running = 1;
    return 0;
}

int gains_reloader_take(gains_reloader *r, lfjc_real *p)
{
    int took = 0;
    if (!__atomic_load_n(&r->full, __ATOMIC_ACQUIRE))
        return 0;
    /* The loader holds the lock only for a copy of np values: if it has it now, the gains
     * are taken at the next sample instead of waiting here. */
    if (pthread_mutex_trylock(&r->lock) != 0)
        return 0;
    if (r->full) {
        memcpy(p, r->slot, (size_t)r->ctrl->np * sizeof p[0]);
        r->full = 0;
        took = 1;
    }
    pthread_mutex_unlock(&r->lock);
    return took;
}

void gains_reloader_stop(gains_reloader *r)
{
    if (!r->running)
        return;
    struct timespec until;
    __atomic_store_n(&r->stopping, 1, __ATOMIC_RELEASE);
    rt_wake_reload_waiter();
    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_nsec += 200000000L;
    if (until.tv_nsec >= 1000000000L) {
        until.tv_sec++;
        until.tv_nsec -= 1000000000L;
    }
    if (pthread_timedjoin_np(r->thread, NULL, &until) != 0) {
        /* Still reading (a file that blocks: a FIFO without a writer, a hung network
         * mount): the run has ended, so that read is abandoned (open and read are
         * cancellation points) and counted as a refusal. */
        pthread_cancel(r->thread);
        pthread_join(r->thread, NULL);
        snprintf(r->err, sizeof r->err, "--gains: reading %s had not ended when the run did", r->path);
        r->errors++;
    }
    r->running = 0;
}
