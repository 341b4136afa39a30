/* Without the HIL SDK, --daq quanser says so in one line and exits 3, writing nothing. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "test_util.h"

int main(int argc, char **argv)
{
    char log_path[2048], err_path[2048];
    int ok = 0, rc;
    char *err;
    if (argc != 3)
        return 2;
    tu_path(log_path, sizeof log_path, argv[2], "no_quanser.csv");
    tu_path(err_path, sizeof err_path, argv[2], "no_quanser.stderr");
    tu_remove_run(log_path);
    {
        char *a[] = {argv[1], "--daq", "quanser", "--board", "q2_usb", "--controller", "agdi",
                     "--reference", "square", "--duration", "1", "--log", log_path, NULL};
        rc = tu_run(a, NULL, err_path);
    }
    err = tu_read_file(err_path);
    CHECK(rc == 3, "exit code 3 for a backend this build lacks (got %d)", rc); ok++;
    CHECK(tu_stderr_lines(err_path) == 1 && err != NULL && strstr(err, "no Quanser backend") != NULL,
          "one line saying there is no Quanser backend: %s", err ? err : ""); ok++;
    CHECK(!tu_exists(log_path), "no log written"); ok++;
    free(err);
    return tu_finish("test_no_quanser", ok);
}
