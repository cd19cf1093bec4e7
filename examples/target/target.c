/* A reference real-time target for pilc's trial-level protocol (version 2, docs/realtime.md), in C99 + POSIX.
 *
 * It runs whole trials at its own clock: the generated controller (pilc export ... --c DIR: pilc.h, pilc.c)
 * closes the loop around a simulated plant (plant.h, written by pilc.export.plant_to_c from a pilc model),
 * every sample woken at its absolute deadline t0 + p dt by clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME).
 * The workstation uploads the reference and the trial's feedforward (LOAD), starts the trial (RUN) and fetches
 * the recorded trial (FETCH); the learning happens there, between trials (pilc machine run --mode trial).
 * Build (the tests do):
 *     cc -std=c99 -Wall -Wextra -Werror -pedantic -O2 -I DIR target.c DIR/pilc.c -o target
 *     ./target PORT DT_SECONDS [rt] [key=FILE] [host=ADDRESS]
 * With "rt" it locks its memory and asks for SCHED_FIFO priority 80 (a PREEMPT_RT PC's setting; it says on
 * stderr whether it got it). On Linux the timer slack is set to 1 ns, so a wake-up is not deferred by the
 * default 50 us.
 * With key=FILE (the pre-shared key of pilc's --key-file: the file's bytes less one trailing newline, at least
 * 16, chmod 600) every datagram carries the HMAC-SHA256 tag of protocol version 2 and an untagged or wrongly
 * tagged one is refused (AUTH_FAILED); host=ADDRESS binds another address than 127.0.0.1 and needs a key.
 * Replace plant_reset / plant_output / plant_advance by the machine's I/O.
 */
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <math.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#include "hmac_sha256.h"
#include "pilc.h"
#include "plant.h"

#define MU pilc_NU
#define MY pilc_NY
#define T pilc_T
#define NS pilc_NS
#define NFF pilc_NFF
#define PER_SAMPLE (MY + MU + NS + 2) /* y, u, s, lateness (s), slack (s) */
#define UPLOAD (T * MY + T * NFF)     /* the reference, then the feedforward */
#define TRIALS 1000000
#define CHUNK 1024                    /* float64 values per datagram at most */
#define LEASE 5.0

typedef struct {
    char magic[4];
    uint8_t version, type;
    uint16_t status;
    uint32_t session, trial, sample;
    uint16_t count, flags;
    uint64_t seq;
} header_t; /* 32 bytes, little-endian, no padding on x86-64 / ARM64 */

static double upload[UPLOAD > 0 ? UPLOAD : 1];
static double record[T * PER_SAMPLE];
static double summary[3]; /* tripped_at, deadline misses, samples */
static pilc_state controller;
static double plant_x[PLANT_NX > 0 ? PLANT_NX : 1];

static void plant_reset(void) { memset(plant_x, 0, sizeof plant_x); }

static void plant_output(double *y)
{
    int i, j;
    for (i = 0; i < MY; i++) {
        double sum = 0;
        for (j = 0; j < PLANT_NX; j++) sum += plant_C[i][j] * plant_x[j];
        y[i] = sum;
    }
}

static void plant_advance(const double *u)
{
    double next[PLANT_NX > 0 ? PLANT_NX : 1];
    int i, j;
    for (i = 0; i < PLANT_NX; i++) {
        double sum = 0;
        for (j = 0; j < PLANT_NX; j++) sum += plant_A[i][j] * plant_x[j];
        for (j = 0; j < MU; j++) sum += plant_B[i][j] * u[j];
        next[i] = sum;
    }
    memcpy(plant_x, next, sizeof(double) * PLANT_NX);
}

static double seconds(const struct timespec *t) { return (double)t->tv_sec + 1e-9 * (double)t->tv_nsec; }

static struct timespec add_ns(struct timespec t, long long ns)
{
    long long total = (long long)t.tv_nsec + ns;
    t.tv_sec += (time_t)(total / 1000000000LL);
    t.tv_nsec = (long)(total % 1000000000LL);
    return t;
}

/* One trial at the target's clock: sample p starts at t0 + p dt (absolute, so lateness never accumulates). */
static void run_trial(double dt)
{
    struct timespec t0, deadline, now;
    long long dt_ns = (long long)llround(dt * 1e9);
    double y[MY], u[MU];
    long p, misses = 0;
    int i;
    plant_reset();
    pilc_start_trial(&controller, NFF > 0 ? upload + T * MY : NULL);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (p = 0; p < T; p++) {
        double *row = record + p * PER_SAMPLE;
        deadline = add_ns(t0, dt_ns * p);
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL) != 0) {
        }
        clock_gettime(CLOCK_MONOTONIC, &now);
        row[MY + MU + NS] = seconds(&now) - seconds(&deadline);
        plant_output(y);
        pilc_step(&controller, y, upload + p * MY, u);
        plant_advance(u);
        clock_gettime(CLOCK_MONOTONIC, &now);
        deadline = add_ns(t0, dt_ns * (p + 1));
        row[MY + MU + NS + 1] = seconds(&deadline) - seconds(&now);
        if (row[MY + MU + NS + 1] < 0) misses++;
        for (i = 0; i < MY; i++) row[i] = y[i];
        for (i = 0; i < MU; i++) row[MY + i] = u[i];
        for (i = 0; i < NS; i++) row[MY + MU + i] = controller.s[i];
    }
    summary[0] = (double)controller.tripped_at;
    summary[1] = (double)misses;
    summary[2] = (double)T;
}

static size_t reply(uint8_t *out, const header_t *request, uint8_t type, uint16_t status, const double *values,
                    uint16_t count, const char *text)
{
    header_t h = *request;
    size_t length;
    h.type = type;
    h.status = status;
    h.count = count;
    h.flags = 0;
    memcpy(out, &h, 32);
    if (count) memcpy(out + 32, values, 8u * count);
    length = 32 + 8u * count;
    if (text) {
        memcpy(out + length, text, strlen(text));
        length += strlen(text);
    }
    return length;
}

static uint8_t key[256];
static size_t key_length; /* 0: no key */

/* The key file as pilc.machine.protocol.load_key reads it; returns 0 when it is not acceptable. */
static int load_key(const char *path)
{
    struct stat info;
    FILE *file;
    size_t n;
    if (stat(path, &info) != 0 || !S_ISREG(info.st_mode) || (info.st_mode & 077)) return 0;
    file = fopen(path, "rb");
    if (!file) return 0;
    n = fread(key, 1, sizeof key, file);
    fclose(file);
    if (n > 0 && key[n - 1] == '\n') n--;
    if (n > 0 && key[n - 1] == '\r') n--;
    key_length = n;
    return n >= 16 && n < sizeof key;
}

static double monotonic(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return seconds(&t);
}

int main(int argc, char **argv)
{
    static uint8_t in[65536], out[65536];
    struct sockaddr_in me, holder, from;
    socklen_t me_length = sizeof me, from_length;
    double dt = argc > 2 ? atof(argv[2]) : PLANT_DT, seen = 0;
    const char *host = "127.0.0.1";
    int rt = 0, arg;
    uint32_t session = 0, run_trial_index = 0, run_serial = 0;
    int held = 0, have_run = 0;
    uint64_t floor_seq;
    struct timespec wall;
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    memset(&me, 0, sizeof me);
    memset(&holder, 0, sizeof holder);
    me.sin_family = AF_INET;
    me.sin_port = htons(argc > 1 ? (uint16_t)atoi(argv[1]) : 0);
    for (arg = 3; arg < argc; arg++) {
        if (strcmp(argv[arg], "rt") == 0) {
            rt = 1;
        } else if (strncmp(argv[arg], "key=", 4) == 0) {
            if (!load_key(argv[arg] + 4)) {
                fprintf(stderr, "target: key file %s: missing, readable by others, or under 16 bytes\n", argv[arg] + 4);
                return 1;
            }
        } else if (strncmp(argv[arg], "host=", 5) == 0) {
            host = argv[arg] + 5;
        } else {
            fprintf(stderr, "target: unknown option %s (rt, key=FILE, host=ADDRESS)\n", argv[arg]);
            return 1;
        }
    }
    if (strcmp(host, "127.0.0.1") != 0 && key_length == 0) {
        fprintf(stderr, "target: host=%s is not loopback: give key=FILE\n", host);
        return 1;
    }
    if (inet_pton(AF_INET, host, &me.sin_addr) != 1) {
        fprintf(stderr, "target: host=%s is not an IPv4 address\n", host);
        return 1;
    }
    if (!(dt > 0) || bind(s, (struct sockaddr *)&me, sizeof me) != 0) {
        perror("target: bind (or dt <= 0)");
        return 1;
    }
    getsockname(s, (struct sockaddr *)&me, &me_length);
#ifdef __linux__
    prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
#endif
    if (rt) {
        struct sched_param priority;
        memset(&priority, 0, sizeof priority);
        priority.sched_priority = 80;
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0 || sched_setscheduler(0, SCHED_FIFO, &priority) != 0) {
            perror("target: rt (memory lock, SCHED_FIFO 80) refused; running with the default scheduling");
        } else {
            fprintf(stderr, "target: SCHED_FIFO 80, memory locked\n");
        }
    }
    fprintf(stderr, "target: %d input(s) / %d output(s), %d samples per trial at dt = %g s; listening on "
            "udp://%s:%u (%s)\n", MU, MY, T, dt, host, ntohs(me.sin_port),
            key_length ? "HMAC-SHA256 key" : "no key: loopback only");
    clock_gettime(CLOCK_REALTIME, &wall);
    floor_seq = (uint64_t)wall.tv_sec * 1000000000u + (uint64_t)wall.tv_nsec;
    pilc_init(&controller);
    for (;;) {
        header_t h;
        size_t length;
        ssize_t n;
        int from_holder, busy, tagged, accepted = 0;
        size_t body;
        from_length = sizeof from;
        n = recvfrom(s, in, sizeof in, 0, (struct sockaddr *)&from, &from_length);
        if (n < 32 || memcmp(in, "PILC", 4) != 0 || in[4] != 2) continue;
        memcpy(&h, in, 32);
        tagged = (h.flags & 1u) != 0;
        body = (size_t)n - (tagged ? 32u : 0u);
        from_holder = held && h.session == session && from.sin_addr.s_addr == holder.sin_addr.s_addr
                      && from.sin_port == holder.sin_port;
        busy = held && !from_holder && monotonic() - seen < LEASE;
        if (h.flags & ~1u) {
            length = reply(out, &h, 0xFF, 1, NULL, 0, "unknown flags");
        } else if (key_length == 0 && tagged) {
            length = reply(out, &h, 0xFF, 9, NULL, 0, "this target has no key");
        } else if (key_length > 0 && !tagged) {
            length = reply(out, &h, 0xFF, 9, NULL, 0, "the datagram carries no tag and this target has a key");
        } else if (tagged && n < 64) {
            length = reply(out, &h, 0xFF, 1, NULL, 0, "too short for a tag");
        } else if (key_length > 0 && (hmac_sha256(key, key_length, in, body, out), !same_tag(out, in + body))) {
            length = reply(out, &h, 0xFF, 9, NULL, 0, "the tag does not match");
        } else if (body != 32 + 8u * h.count) {
            length = reply(out, &h, 0xFF, 1, NULL, 0, "count does not fit the length");
        } else if (h.type == 1) { /* HELLO */
            double hello[9];
            hello[0] = 2; hello[1] = MU; hello[2] = MY; hello[3] = T; hello[4] = dt; hello[5] = TRIALS;
            hello[6] = LEASE; hello[7] = (double)(floor_seq >> 32); hello[8] = (double)(floor_seq & 0xFFFFFFFFu);
            length = reply(out, &h, 0x81, 0, hello, 9, NULL);
        } else if (h.type < 4 || h.type > 8) {
            length = reply(out, &h, 0xFF, 3, NULL, 0, "a trial-level target: HELLO, RELEASE, TARGET, LOAD, RUN, FETCH");
        } else if (h.seq < floor_seq) {
            length = reply(out, &h, 0xFF, 10, NULL, 0, "sequence number below the lowest accepted");
        } else if (busy) {
            length = reply(out, &h, 0xFF, 8, NULL, 0, "the target is held by another session");
        } else {
            accepted = 1;
            if (!from_holder) { /* a new holder */
                holder = from; session = h.session; held = 1; from_holder = 1; have_run = 0;
            }
            if (h.type == 4) { /* RELEASE */
                length = reply(out, &h, 0x84, 0, NULL, 0, NULL);
                held = 0; from_holder = 0; have_run = 0;
                floor_seq = h.seq + 1;
            } else if (h.type == 5) { /* TARGET: NFF, NS, the controller key (16 bytes) as 4 words of 32 bits */
                double values[6];
                const char *key = pilc_CONTROLLER_KEY;
                int i;
                values[0] = NFF; values[1] = NS;
                for (i = 0; i < 4; i++) {
                    char word[9];
                    memcpy(word, key + 8 * i, 8);
                    word[8] = 0;
                    values[2 + i] = (double)strtoul(word, NULL, 16);
                }
                length = reply(out, &h, 0x85, 0, values, 6, NULL);
            } else if (h.type == 6) { /* LOAD: values at offset `sample` of [reference; feedforward] */
                if ((unsigned long)h.sample + h.count > (unsigned long)UPLOAD) {
                    length = reply(out, &h, 0xFF, 6, NULL, 0, "LOAD past the reference and feedforward");
                } else {
                    double next = (double)h.sample + h.count;
                    int finite = 1;
                    uint16_t i;
                    for (i = 0; i < h.count; i++) {
                        double v;
                        memcpy(&v, in + 32 + 8u * i, 8);
                        if (!isfinite(v)) finite = 0;
                    }
                    if (!finite) {
                        length = reply(out, &h, 0xFF, 7, NULL, 0, "the values must be finite");
                    } else {
                        memcpy(upload + h.sample, in + 32, 8u * h.count);
                        have_run = 0;
                        length = reply(out, &h, 0x86, 0, &next, 1, NULL);
                    }
                }
            } else if (h.type == 7) { /* RUN trial `trial` (serial in `sample`): a resend gets the same summary */
                if (h.trial >= TRIALS) {
                    length = reply(out, &h, 0xFF, 6, NULL, 0, "trial index past the limit");
                } else {
                    if (!(have_run && h.trial == run_trial_index && h.sample == run_serial)) {
                        run_trial(dt);
                        have_run = 1; run_trial_index = h.trial; run_serial = h.sample;
                    }
                    length = reply(out, &h, 0x87, 0, summary, 3, NULL);
                }
            } else { /* FETCH: up to `count`... the record from offset `sample` */
                if (!have_run || h.trial != run_trial_index) {
                    length = reply(out, &h, 0xFF, 5, NULL, 0, "FETCH of a trial this session did not RUN");
                } else if (h.sample >= (uint32_t)(T * PER_SAMPLE)) {
                    length = reply(out, &h, 0xFF, 6, NULL, 0, "FETCH past the record");
                } else {
                    uint32_t left = (uint32_t)(T * PER_SAMPLE) - h.sample;
                    length = reply(out, &h, 0x88, 0, record + h.sample, (uint16_t)(left < CHUNK ? left : CHUNK), NULL);
                }
            }
        }
        if (accepted && from_holder) {
            seen = monotonic();
            if (h.seq >= floor_seq) floor_seq = h.seq + 1;
        }
        if (key_length > 0) { /* every reply carries the tag, ERROR replies too */
            out[22] = 1;
            out[23] = 0;
            hmac_sha256(key, key_length, out, length, out + length);
            length += 32;
        }
        sendto(s, out, length, 0, (struct sockaddr *)&from, from_length);
    }
}
