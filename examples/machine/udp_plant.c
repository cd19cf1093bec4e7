/* The plant's side of pilc's UDP protocol (version 2, docs/machine.md) in C, without a key.
 *
 * A first-order plant x(p+1) = 0.9 x(p) + 0.1 u(p), y = x, without noise: the
 * plant of examples/machine/first_order.toml. Build and run:
 *     cc -O2 -o udp_plant udp_plant.c -lm && ./udp_plant 5701
 *     pilc machine run examples/machine/first_order.toml --plant udp://127.0.0.1:5701 --trials 5 --dt 0 --json
 * The second command prints the E of `pilc run examples/machine/first_order.toml --json`.
 * Replace plant_reset/plant_step by your machine's I/O. It binds 127.0.0.1 only: a plant on a network
 * needs the key and the HMAC-SHA256 tag of docs/machine.md (e.g. OpenSSL's HMAC()).
 */
#include <arpa/inet.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

enum { MU = 1, MY = 1, SAMPLES = 100, TRIALS = 1000 };
static const double LEASE = 5.0;                       /* s of silence before a session's hold lapses */

#pragma pack(push, 1)
typedef struct {
    char magic[4];            /* "PILC" */
    uint8_t version, type;    /* 2; HELLO 1, RESET 2, STEP 3, RELEASE 4, reply = type | 0x80, ERROR 0xFF */
    uint16_t status;          /* error code in ERROR replies */
    uint32_t session, trial, sample;
    uint16_t count, flags;    /* float64 values that follow; bit 0: a tag ends the datagram */
    uint64_t seq;             /* sequence number, echoed */
} header_t;                   /* 32 bytes, little-endian (x86, ARM: no byte swapping) */
#pragma pack(pop)

static double state;
static void plant_reset(uint32_t trial, double y[MY]) { (void)trial; state = 0.0; y[0] = state; }
static void plant_step(const double u[MU], double y[MY]) { state = 0.9 * state + 0.1 * u[0]; y[0] = state; }

typedef struct { uint8_t bytes[32 + 9 * 8 + 128]; size_t length; } reply_t;

static void make_reply(reply_t *out, const header_t *request, uint8_t type, uint16_t status,
                       const double *values, uint16_t count, const char *text) {
    header_t h = *request;
    h.type = type; h.status = status; h.count = count; h.flags = 0;
    memcpy(out->bytes, &h, 32);
    if (count) memcpy(out->bytes + 32, values, 8u * count);
    out->length = 32 + 8u * count;
    if (text) { size_t n = strlen(text); memcpy(out->bytes + out->length, text, n); out->length += n; }
}

static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }

int main(int argc, char **argv) {
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    struct sockaddr_in me = {0};
    me.sin_family = AF_INET;
    me.sin_port = htons(argc > 1 ? (uint16_t)atoi(argv[1]) : 5701);
    me.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t me_length = sizeof me;
    if (bind(s, (struct sockaddr *)&me, sizeof me) != 0) { perror("bind"); return 1; }
    getsockname(s, (struct sockaddr *)&me, &me_length);                  /* the port, when 0 was asked */
    fprintf(stderr, "listening on udp://127.0.0.1:%u\n", ntohs(me.sin_port));

    struct timespec wall; clock_gettime(CLOCK_REALTIME, &wall);
    uint64_t floor_seq = (uint64_t)wall.tv_sec * 1000000000u + (uint64_t)wall.tv_nsec; /* below: replays */
    double reset_y[MY], step_y[MY], seen = 0;
    uint32_t session = 0, trial = 0, serial = 0, last_sample = 0;
    struct sockaddr_in holder = {0};
    int held = 0, have_reset = 0, have_step = 0;
    for (;;) {
        uint8_t in[1500];
        struct sockaddr_in from; socklen_t from_length = sizeof from;
        ssize_t n = recvfrom(s, in, sizeof in, 0, (struct sockaddr *)&from, &from_length);
        header_t h;
        reply_t reply;
        double y[MY], u[MU];
        if (n < 8 || memcmp(in, "PILC", 4) != 0) continue;                   /* not for us */
        if (in[4] != 2) {                     /* another version: a 24-byte version-1 layout ERROR, status 2 */
            const char *text = "this plant speaks protocol version 2";
            memset(reply.bytes, 0, 24);
            memcpy(reply.bytes, in, n < 20 ? (size_t)n : 20);
            reply.bytes[4] = 2; reply.bytes[5] = 0xFF; reply.bytes[6] = 2; reply.bytes[7] = 0;
            memcpy(reply.bytes + 24, text, strlen(text));
            sendto(s, reply.bytes, 24 + strlen(text), 0, (struct sockaddr *)&from, from_length);
            continue;
        }
        if (n < 32) continue;                                                /* no header to echo */
        memcpy(&h, in, 32);
        int from_holder = held && h.session == session && from.sin_addr.s_addr == holder.sin_addr.s_addr
                          && from.sin_port == holder.sin_port;
        int busy = held && !from_holder && now() - seen < LEASE;
        if (h.flags & ~1u) {
            make_reply(&reply, &h, 0xFF, 1, NULL, 0, "unknown flags");
        } else if (h.flags & 1u) {
            make_reply(&reply, &h, 0xFF, 9, NULL, 0, "this plant has no key");
        } else if ((size_t)n != 32 + 8u * h.count) {
            make_reply(&reply, &h, 0xFF, 1, NULL, 0, "count does not fit the length");
        } else if (h.type == 1) {                                           /* HELLO */
            double hello[9] = {2, MU, MY, SAMPLES, NAN, TRIALS, LEASE, (double)(floor_seq >> 32),
                               (double)(floor_seq & 0xFFFFFFFFu)};
            make_reply(&reply, &h, 0x81, 0, hello, 9, NULL);
        } else if (h.type < 2 || h.type > 4) {
            make_reply(&reply, &h, 0xFF, 3, NULL, 0, "unknown request type");
        } else if (h.seq < floor_seq) {
            make_reply(&reply, &h, 0xFF, 10, NULL, 0, "sequence number below the lowest accepted");
        } else if (busy) {
            make_reply(&reply, &h, 0xFF, 8, NULL, 0, "the plant is held by another session");
        } else if (h.type == 2) {                                           /* RESET */
            if (from_holder && have_reset && h.trial == trial && h.sample == serial) {
                make_reply(&reply, &h, 0x82, 0, reset_y, MY, NULL);         /* a resend: no new reset */
            } else if (h.trial >= TRIALS) {
                make_reply(&reply, &h, 0xFF, 6, NULL, 0, "trial index past the limit");
            } else {
                plant_reset(h.trial, reset_y);
                make_reply(&reply, &h, 0x82, 0, reset_y, MY, NULL);
                holder = from; session = h.session; trial = h.trial; serial = h.sample;
                held = 1; from_holder = 1; have_reset = 1; have_step = 0;
            }
        } else if (h.type == 3) {                                           /* STEP */
            uint32_t expected = have_step ? last_sample + 1 : 0;
            if (!from_holder || !have_reset || h.trial != trial) {
                make_reply(&reply, &h, 0xFF, 5, NULL, 0, "STEP for a trial that was not RESET in this session");
            } else if (have_step && h.sample == last_sample) {
                make_reply(&reply, &h, 0x83, 0, step_y, MY, NULL);          /* a resend: never step twice */
            } else if (h.sample != expected) {
                make_reply(&reply, &h, 0xFF, 5, NULL, 0, "STEP out of order");
            } else if (h.sample >= SAMPLES) {
                make_reply(&reply, &h, 0xFF, 6, NULL, 0, "past the trial");
            } else if (h.count != MU) {
                make_reply(&reply, &h, 0xFF, 4, NULL, 0, "wrong number of inputs");
            } else {
                memcpy(u, in + 32, sizeof u);
                if (!isfinite(u[0])) {
                    make_reply(&reply, &h, 0xFF, 7, NULL, 0, "the input must be finite");
                } else {
                    plant_step(u, y);
                    memcpy(step_y, y, sizeof y);
                    make_reply(&reply, &h, 0x83, 0, step_y, MY, NULL);
                    last_sample = h.sample; have_step = 1;
                }
            }
        } else {                                                            /* RELEASE */
            make_reply(&reply, &h, 0x84, 0, NULL, 0, NULL);
            if (from_holder) {                      /* only the holder's RELEASE moves the floor (rule 3) */
                held = 0; have_reset = 0; have_step = 0; from_holder = 0;
                if (h.seq >= floor_seq) floor_seq = h.seq + 1;
            }
        }
        if (from_holder) { seen = now(); if (h.seq >= floor_seq) floor_seq = h.seq + 1; }
        sendto(s, reply.bytes, reply.length, 0, (struct sockaddr *)&from, from_length);
    }
}
