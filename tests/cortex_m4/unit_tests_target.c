/* The host unit tests of the core (tests/firmware/: the runner and its suites) on the emulated
 * Cortex-M4: the same sources, cross-compiled, with newlib's stdio over semihosting (librdimon),
 * so every suite also checks the core as the target compiler builds it. test_main.c is compiled
 * with main renamed to fw_tests_main; this file supplies the target's main around it. */
#include <stdio.h>

#include "semihosting.h"

void initialise_monitor_handles(void); /* librdimon: stdin/stdout/stderr on the host console */
int fw_tests_main(int argc, char **argv);

int main(void)
{
    char **argv;
    const int argc = sh_args(&argv);
    initialise_monitor_handles();
    const int status = fw_tests_main(argc, argv);
    fflush(stdout);
    fflush(stderr);
    sh_exit(status);
}
