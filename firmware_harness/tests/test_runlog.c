/* The run log's ring and writer thread, driven directly:
 * - rows far beyond the ring, as fast as they come (unpaced: the loop waits), all reach
 *   the file in order, complete;
 * - paced (no waiting): rows handed out faster than the writer can go fill the ring, the
 *   next row is refused and the log marked failed, and the file keeps every row before
 *   it, without a gap;
 * - a writer that cannot write (the file size limit is hit) marks the log failed,
 *   and finish reports it and leaves no file;
 * - free without finish removes the temporary file;
 * - a name planted beside the log (a symlink at the temporary name of earlier versions,
 *   <log>.tmp.<pid>) is neither followed nor removed: the temporary file is created with
 *   O_EXCL under a random name. */
#define _POSIX_C_SOURCE 200809L
#include <glob.h>
#include <signal.h>
#include <stdio.h>
#include <sys/resource.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "runlog.h"
#include "test_util.h"

static const char *const names[2] = {"d0", "d1"};
#define NCOLS (RUNLOG_FIXED_COLS + 2)

static void fill(double *row, long i)
{
    int j;
    for (j = 0; j < NCOLS; j++)
        row[j] = (double)i + 0.125 * j;
}

/* Rows 0..n-1 as fill() wrote them, each line complete. */
static int file_holds_rows(const char *path, long n)
{
    char *header = NULL;
    double *d = NULL;
    int cols = 0, good;
    long rows = tu_read_csv(path, &header, &d, &cols), i;
    char *text = tu_read_file(path);
    good = rows == n && cols == NCOLS && header != NULL &&
           strcmp(header, LFJC_LOG_HEADER ",d0,d1") == 0 && text != NULL &&
           tu_count_lines(text) == n + 1 && text[strlen(text) - 1] == '\n';
    for (i = 0; good && i < n; i++)
        good = d[i * NCOLS] == (double)i && d[i * NCOLS + NCOLS - 1] == (double)i + 0.125 * (NCOLS - 1);
    free(header);
    free(d);
    free(text);
    return good;
}

/* A temporary file of this process beside ``path`` (<path>.tmp.<pid>.XXXXXX). */
static int tmp_exists(const char *path)
{
    char pat[2200];
    glob_t g;
    int n;
    snprintf(pat, sizeof pat, "%s.tmp.%ld.*", path, (long)getpid());
    n = glob(pat, 0, NULL, &g) == 0 ? (int)g.gl_pathc : 0;
    if (n > 0)
        globfree(&g);
    return n > 0;
}

int main(int argc, char **argv)
{
    char path[2048], err[512];
    runlog l;
    long i, n;
    int ok = 0;
    if (argc != 2)
        return 2;

    /* 1. Unpaced: 5 rings' worth of rows; the loop waits whenever the ring is full. */
    tu_path(path, sizeof path, argv[1], "runlog_wait.csv");
    remove(path);
    n = 5 * RUNLOG_RING_ROWS + 7;
    CHECK(runlog_open(&l, path, n, 2, names, err, sizeof err) == 0, "open: %s", err);
    for (i = 0; i < n; i++) {
        double *row = runlog_next_row(&l);
        if (row == NULL)
            break;
        fill(row, i);
    }
    CHECK(i == n && !runlog_failed(&l), "every row accepted (%ld of %ld)", i, n); ok++;
    CHECK(runlog_next_row(&l) == NULL, "no row past the capacity"); ok++;
    CHECK(runlog_finish(&l, err, sizeof err) == 0, "finish: %s", err); ok++;
    runlog_free(&l);
    CHECK(file_holds_rows(path, n), "the file holds all %ld rows in order", n); ok++;
    CHECK(!tmp_exists(path), "no temporary file left"); ok++;
    remove(path);

    /* 2. Paced: never wait. Rows come far faster than they can be formatted, so the ring
     * fills; the first refused row marks the log failed. */
    tu_path(path, sizeof path, argv[1], "runlog_drop.csv");
    remove(path);
    n = 1000L * RUNLOG_RING_ROWS;
    CHECK(runlog_open(&l, path, n, 2, names, err, sizeof err) == 0, "open: %s", err);
    l.wait_when_full = 0;
    for (i = 0; i < n; i++) {
        double *row = runlog_next_row(&l);
        if (row == NULL)
            break;
        fill(row, i);
    }
    CHECK(i < n && runlog_failed(&l) && l.n == i, "a full ring refuses a row and marks the log "
          "failed (at row %ld)", i); ok++;
    CHECK(i >= RUNLOG_RING_ROWS, "not before the ring is full (%ld rows)", i); ok++;
    CHECK(runlog_finish(&l, err, sizeof err) == 0, "finish keeps the rows: %s", err); ok++;
    runlog_free(&l);
    CHECK(file_holds_rows(path, i), "the file holds the %ld rows before the refused one", i); ok++;
    CHECK(!tmp_exists(path), "no temporary file left"); ok++;
    remove(path);

    /* 3. The writer's file cannot be written: the file size limit stops it (EFBIG). */
    {
        struct timespec ms = {0, 1000000L};
        struct rlimit old, lim;
        CHECK(getrlimit(RLIMIT_FSIZE, &old) == 0, "getrlimit");
        lim = old;
        lim.rlim_cur = 64 * 1024;
        signal(SIGXFSZ, SIG_IGN); /* a write past the limit fails with EFBIG instead */
        CHECK(setrlimit(RLIMIT_FSIZE, &lim) == 0, "setrlimit");
        tu_path(path, sizeof path, argv[1], "runlog_full.csv");
        remove(path);
        n = 4 * RUNLOG_RING_ROWS;
        CHECK(runlog_open(&l, path, n, 2, names, err, sizeof err) == 0, "open: %s", err);
        for (i = 0; i < n && !runlog_failed(&l); i++) {
            double *row = runlog_next_row(&l);
            if (row != NULL)
                fill(row, i);
            if (i % 1000 == 0)
                nanosleep(&ms, NULL); /* as a paced loop: time for the writer to flush */
        }
        CHECK(runlog_failed(&l), "a failed write marks the log failed"); ok++;
        CHECK(runlog_finish(&l, err, sizeof err) != 0 && strstr(err, "too large") != NULL,
              "finish reports the write error (%s)", err); ok++;
        runlog_free(&l);
        CHECK(setrlimit(RLIMIT_FSIZE, &old) == 0, "setrlimit back");
        signal(SIGXFSZ, SIG_DFL);
        CHECK(!tu_exists(path) && !tmp_exists(path), "neither the log nor its temporary file is left"); ok++;
    }

    /* 5. A symlink planted at the old predictable temporary name, pointing at a victim. */
    {
        char t[2200], victim[2048];
        FILE *v;
        char *text;
        tu_path(path, sizeof path, argv[1], "runlog_planted.csv");
        tu_path(victim, sizeof victim, argv[1], "runlog_victim.txt");
        snprintf(t, sizeof t, "%s.tmp.%ld", path, (long)getpid());
        remove(path);
        remove(t);
        v = fopen(victim, "w");
        CHECK(v != NULL && fputs("keep me\n", v) >= 0 && fclose(v) == 0, "victim %s", victim);
        CHECK(symlink(victim, t) == 0, "symlink %s", t);
        CHECK(runlog_open(&l, path, 10, 2, names, err, sizeof err) == 0, "open: %s", err);
        for (i = 0; i < 10; i++)
            fill(runlog_next_row(&l), i);
        CHECK(runlog_finish(&l, err, sizeof err) == 0, "finish: %s", err); ok++;
        runlog_free(&l);
        text = tu_read_file(victim);
        CHECK(text != NULL && strcmp(text, "keep me\n") == 0, "the victim is untouched"); ok++;
        free(text);
        CHECK(file_holds_rows(path, 10), "the log is written under its own name"); ok++;
        CHECK(remove(t) == 0, "the planted link is still there, not followed or removed"); ok++;
        remove(victim);
        remove(path);
    }

    /* 4. Free without finish (the benchmark, an error before the loop). */
    tu_path(path, sizeof path, argv[1], "runlog_free.csv");
    CHECK(runlog_open(&l, path, 10, 2, names, err, sizeof err) == 0, "open: %s", err);
    fill(runlog_next_row(&l), 0);
    CHECK(tmp_exists(path), "the temporary file exists while open"); ok++;
    runlog_free(&l);
    CHECK(!tmp_exists(path) && !tu_exists(path), "free removes it and writes no log"); ok++;

    /* 5. The one JSON string writer: quotes, backslashes and control characters escaped
     * (a rig report's message with a carriage return stays valid JSON), NULL as null. */
    {
        char buf[128];
        size_t got;
        FILE *f = tmpfile();
        CHECK(f != NULL, "tmpfile");
        runlog_json_string(f, "a\"b\\c\r\x01");
        fputc(' ', f);
        runlog_json_string(f, NULL);
        rewind(f);
        got = fread(buf, 1, sizeof buf - 1, f);
        buf[got] = '\0';
        fclose(f);
        CHECK(strcmp(buf, "\"a\\\"b\\\\c\\u000d\\u0001\" null") == 0, "JSON string: %s", buf); ok++;
    }
    return tu_finish("test_runlog", ok);
}
