/* suspension-ecu: the ECU on a Linux SocketCAN interface (docs/firmware.md).
 *
 *   suspension-ecu --iface IFACE [--mode triggered|periodic] [--timeout-ms N]
 *
 * Exit status: 0 after SIGINT/SIGTERM, 2 bad arguments, 3 interface missing or down at start, or
 * removed or unusable while running (going down while running is bus silence, not an exit). */
#define _DEFAULT_SOURCE /* sigaction, timerfd */

#include <errno.h>
#include <inttypes.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include "controller_schedule.h"
#include "controller_tables.h"
#include "ecu.h"
#include "socketcan.h"
#include "suspension.h"

#define EXIT_USAGE         2
#define EXIT_INTERFACE     3
#define DEFAULT_TIMEOUT_MS 2000u
#define MAX_TIMEOUT_MS     3600000u

static volatile sig_atomic_t stop_requested;

static void on_stop_signal(int signo)
{
    (void)signo;
    stop_requested = 1;
}

typedef struct {
    const char *iface;
    ecu_run_mode_t mode;
    uint32_t timeout_ms;
    bool scheduled;
} options_t;

static void usage(FILE *out)
{
    fprintf(
        out,
        "usage: suspension-ecu --iface IFACE [--mode triggered|periodic] [--timeout-ms N]\n"
        "                      [--tables one|scheduled]\n"
        "\n"
        "Active-suspension ECU on a SocketCAN interface: receives SensorFrame (0x%03X), sends\n"
        "ForceCmd (0x%03X) and EcuStatus (0x%03X) every %u steps.\n"
        "\n"
        "  --iface IFACE      CAN interface, e.g. vcan0 (required)\n"
        "  --mode MODE        triggered (default): one control step per received sensor frame,\n"
        "                     answered at once (the bench's lock-step);\n"
        "                     periodic: one step every %u us with the newest frame\n"
        "  --timeout-ms N     triggered mode: bus silence (ms) that puts the ECU in fail-safe,\n"
        "                     1..%u (default %u); it then ramps the force to 0 on its own\n"
        "                     timer, one ForceCmd per period, until frames return (a lock-step\n"
        "                     bench gives a timeout above its longest pause)\n"
        "  --tables TABLES    one (default): the one controller table; scheduled: the %u\n"
        "                     load-scheduled tables (EcuStatus.ActiveTable names the active one)\n"
        "  --help             this text\n"
        "\n"
        "Exit status: 0 on SIGINT/SIGTERM, 2 bad arguments, 3 interface missing or down at\n"
        "start, or removed while running (down while running: fail-safe until it is up).\n",
        SUSPENSION_SENSOR_FRAME_FRAME_ID, SUSPENSION_FORCE_CMD_FRAME_ID,
        SUSPENSION_ECU_STATUS_FRAME_ID, ECU_STATUS_PERIOD, (unsigned)CTRL_SAMPLE_PERIOD_US,
        MAX_TIMEOUT_MS, DEFAULT_TIMEOUT_MS, (unsigned)SCHED_TABLE_COUNT);
}

/* The format attribute lets the compiler check every call's arguments against its format. */
static int usage_error(const char *format, ...) __attribute__((format(printf, 1, 2)));

static int usage_error(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    fputs("suspension-ecu: ", stderr);
    vfprintf(stderr, format, args);
    va_end(args);
    fputs("\n(see suspension-ecu --help)\n", stderr);
    return EXIT_USAGE;
}

/* 0, or the exit status for bad arguments (-1: --help was printed). */
static int parse_args(int argc, char **argv, options_t *opt)
{
    opt->iface = NULL;
    opt->mode = ECU_TRIGGERED;
    opt->timeout_ms = DEFAULT_TIMEOUT_MS;
    opt->scheduled = false;
    for (int i = 1; i < argc; ++i) {
        const char *arg = argv[i];
        if (strcmp(arg, "--help") == 0 || strcmp(arg, "-h") == 0) {
            usage(stdout);
            return -1;
        }
        const char *name = arg;
        const char *value = NULL;
        char name_buf[32];
        const char *eq = strchr(arg, '=');
        if (strncmp(arg, "--", 2) == 0 && eq != NULL && (size_t)(eq - arg) < sizeof name_buf) {
            memcpy(name_buf, arg, (size_t)(eq - arg));
            name_buf[eq - arg] = '\0';
            name = name_buf;
            value = eq + 1;
        }
        const bool known = strcmp(name, "--iface") == 0 || strcmp(name, "--mode") == 0 ||
                           strcmp(name, "--timeout-ms") == 0 || strcmp(name, "--tables") == 0;
        if (!known) {
            return usage_error("unknown argument: %s", arg);
        }
        if (value == NULL) {
            if (i + 1 >= argc) {
                return usage_error("%s needs a value", name);
            }
            value = argv[++i];
        }
        if (strcmp(name, "--iface") == 0) {
            if (value[0] == '\0' || strlen(value) >= IFNAMSIZ) {
                return usage_error("--iface: not an interface name: '%s'", value);
            }
            opt->iface = value;
        } else if (strcmp(name, "--mode") == 0) {
            if (strcmp(value, "triggered") == 0) {
                opt->mode = ECU_TRIGGERED;
            } else if (strcmp(value, "periodic") == 0) {
                opt->mode = ECU_PERIODIC;
            } else {
                return usage_error("--mode: must be triggered or periodic, got '%s'", value);
            }
        } else if (strcmp(name, "--tables") == 0) {
            if (strcmp(value, "one") != 0 && strcmp(value, "scheduled") != 0) {
                return usage_error("--tables: must be one or scheduled, got '%s'", value);
            }
            opt->scheduled = strcmp(value, "scheduled") == 0;
        } else {
            char *end = NULL;
            errno = 0;
            const unsigned long ms = strtoul(value, &end, 10);
            if (end == value || *end != '\0' || errno != 0 || value[0] == '-' || ms < 1u ||
                ms > MAX_TIMEOUT_MS) {
                return usage_error("--timeout-ms: must be an integer 1..3600000, got '%s'", value);
            }
            opt->timeout_ms = (uint32_t)ms;
        }
    }
    if (opt->iface == NULL) {
        return usage_error("--iface IFACE is required");
    }
    return 0;
}

static bool install_signal_handlers(void)
{
    struct sigaction action;
    memset(&action, 0, sizeof action);
    action.sa_handler = on_stop_signal; /* no SA_RESTART: poll() returns EINTR */
    sigemptyset(&action.sa_mask);
    return sigaction(SIGINT, &action, NULL) == 0 && sigaction(SIGTERM, &action, NULL) == 0;
}

/* true when the socket can no longer be used. An interface that goes down (ENETDOWN) is only bus
 * silence: the watchdog or the empty periods put the ECU in fail-safe, and it carries on when the
 * interface comes back up. One that is removed (ENODEV) or any other error ends the ECU. Reading
 * SO_ERROR clears the error, so POLLERR does not repeat. */
static bool socket_failed(int fd, const struct pollfd *p)
{
    if ((p->revents & (POLLHUP | POLLNVAL)) != 0) {
        return true;
    }
    if ((p->revents & POLLERR) == 0) {
        return false;
    }
    int err = 0;
    socklen_t len = sizeof err;
    if (getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) != 0) {
        return true;
    }
    if (err == ENETDOWN) {
        fputs("suspension-ecu: interface down: no frames until it is up again\n", stderr);
        return false;
    }
    return err != 0;
}

/* Arm the one-shot timer for the core's next watchdog deadline (none: disarmed). CLOCK_MONOTONIC,
 * the clock of hal_time_us(), so the deadline neither drifts nor jumps with the wall clock. */
static bool arm_watchdog(int timer, const ecu_t *ecu)
{
    const uint32_t due_us = ecu_idle_due_us(ecu);
    struct itimerspec spec;
    memset(&spec, 0, sizeof spec);
    if (due_us != UINT32_MAX) {
        /* 0 would disarm: a deadline already reached fires after 1 ns */
        spec.it_value.tv_sec = (time_t)(due_us / 1000000u);
        spec.it_value.tv_nsec = (long)(due_us % 1000000u) * 1000L + (due_us == 0u ? 1L : 0L);
    }
    return timerfd_settime(timer, 0, &spec, NULL) == 0;
}

/* One step per received SensorFrame; between frames a timer at the core's watchdog deadline runs
 * its silence supervision (FAILSAFE and one ramp period per T while the bus is silent). */
static int run_triggered(ecu_t *ecu, int can_fd)
{
    const int timer = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK);
    if (timer < 0) {
        perror("suspension-ecu: timerfd");
        return EXIT_INTERFACE;
    }
    struct pollfd p[2] = {{can_fd, POLLIN, 0}, {timer, POLLIN, 0}};
    int status = 0;
    while (!stop_requested && status == 0) {
        if (!arm_watchdog(timer, ecu)) {
            perror("suspension-ecu: timerfd_settime");
            status = EXIT_INTERFACE;
            break;
        }
        const int n = poll(p, 2, -1);
        if (n < 0 && errno != EINTR) {
            perror("suspension-ecu: poll");
            status = EXIT_INTERFACE;
        } else if (n > 0 && socket_failed(can_fd, &p[0])) {
            status = EXIT_INTERFACE;
        } else {
            uint64_t expirations = 0;
            if ((p[1].revents & POLLIN) != 0 && read(timer, &expirations, sizeof expirations) < 0) {
                expirations = 0; /* EAGAIN: re-armed in between; the core reads the clock anyway */
            }
            hal_can_frame_t frame;
            while (hal_can_receive(&frame)) {
                ecu_on_frame(ecu, &frame);
            }
            ecu_on_idle(ecu);
        }
    }
    close(timer);
    return status;
}

static int run_periodic(ecu_t *ecu, int can_fd)
{
    const int timer = timerfd_create(CLOCK_MONOTONIC, 0);
    const long period_ns = (long)CTRL_SAMPLE_PERIOD_US * 1000L;
    const struct itimerspec spec = {{period_ns / 1000000000L, period_ns % 1000000000L},
                                    {period_ns / 1000000000L, period_ns % 1000000000L}};
    if (timer < 0 || timerfd_settime(timer, 0, &spec, NULL) != 0) {
        perror("suspension-ecu: timerfd");
        return EXIT_INTERFACE;
    }
    struct pollfd p[2] = {{timer, POLLIN, 0}, {can_fd, 0, 0}};
    int status = 0;
    while (!stop_requested && status == 0) {
        const int n = poll(p, 2, -1);
        if (n < 0 && errno != EINTR) {
            perror("suspension-ecu: poll");
            status = EXIT_INTERFACE;
        } else if (n > 0 && socket_failed(can_fd, &p[1])) {
            status = EXIT_INTERFACE;
        } else if (n > 0 && (p[0].revents & POLLIN) != 0) {
            uint64_t expirations = 0;
            if (read(timer, &expirations, sizeof expirations) == (ssize_t)sizeof expirations) {
                ecu_on_tick(ecu); /* a late tick shows up as an overrun in the core */
            }
        }
    }
    close(timer);
    return status;
}

int main(int argc, char **argv)
{
    options_t opt;
    const int arg_status = parse_args(argc, argv, &opt);
    if (arg_status != 0) {
        return arg_status < 0 ? 0 : arg_status;
    }
    char err[256];
    const int can_fd = socketcan_open(opt.iface, SUSPENSION_SENSOR_FRAME_FRAME_ID, err, sizeof err);
    if (can_fd < 0) {
        fprintf(stderr, "suspension-ecu: %s\n", err);
        return EXIT_INTERFACE;
    }
    static ecu_t ecu;
    const ecu_config_t config = {opt.mode, CTRL_SAMPLE_PERIOD_US, opt.timeout_ms * 1000u};
    if (!ecu_init(&ecu, &ctrl_tables, &config) ||
        (opt.scheduled && !ecu_use_schedule(&ecu, &ctrl_schedule))) {
        fputs("suspension-ecu: the generated controller tables are invalid (regenerate them)\n",
              stderr);
        return 1;
    }
    if (!install_signal_handlers()) {
        perror("suspension-ecu: sigaction");
        return 1;
    }
    fprintf(stderr,
            "suspension-ecu: %s, %s mode, T = %u us, Fmax = %ld raw, nx = %u, watchdog %u ms\n",
            opt.iface, opt.mode == ECU_TRIGGERED ? "triggered" : "periodic",
            (unsigned)CTRL_SAMPLE_PERIOD_US, (long)ctrl_tables.force_limit_raw, ctrl_tables.nx,
            (unsigned)opt.timeout_ms);
    const int status =
        (opt.mode == ECU_TRIGGERED) ? run_triggered(&ecu, can_fd) : run_periodic(&ecu, can_fd);
    if (status == EXIT_INTERFACE) {
        fprintf(stderr, "suspension-ecu: interface %s failed (removed or unusable)\n", opt.iface);
    }
    fprintf(stderr,
            "suspension-ecu: %" PRIu32 " steps, mode %u, rejected %u, missed %u, overruns %u, "
            "send failures %" PRIu32 "\n",
            ecu.steps, (unsigned)ecu.sup.mode, ecu.sup.rejected, ecu.sup.missed, ecu.sup.overruns,
            ecu.tx_failures);
    close(can_fd);
    return status;
}
