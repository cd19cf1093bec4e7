/* The plant's side of pilc's UDP protocol (version 1, docs/machine.md) in C.
 *
 * A first-order plant x(p+1) = 0.9 x(p) + 0.1 u(p), y = x, without noise: the
 * plant of examples/machine/first_order.toml. Build and run:
 *     cc -O2 -o udp_plant udp_plant.c && ./udp_plant 5701
 *     pilc machine run examples/machine/first_order.toml --plant udp://127.0.0.1:5701 --trials 5 --dt 0 --json
 * The second command prints the E of `pilc run examples/machine/first_order.toml --json`.
 * Replace plant_reset/plant_step by your machine's I/O.
 */
#include <arpa/inet.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

enum { MU = 1, MY = 1, SAMPLES = 100 };

#pragma pack(push, 1)
typedef struct {
    char magic[4];            /* "PILC" */
    uint8_t version, type;    /* 1; HELLO 1, RESET 2, STEP 3, reply = type | 0x80, ERROR 0xFF */
    uint16_t status;          /* error code in ERROR replies */
    uint32_t session, trial, sample;
    uint16_t count, reserved; /* float64 values that follow; 0 */
} header_t;                   /* 24 bytes, little-endian (x86, ARM: no byte swapping) */
#pragma pack(pop)

static double state;
static void plant_reset(uint32_t trial, double y[MY]) { (void)trial; state = 0.0; y[0] = state; }
static void plant_step(const double u[MU], double y[MY]) { state = 0.9 * state + 0.1 * u[0]; y[0] = state; }

typedef struct { uint8_t bytes[24 + 8 * 8]; size_t length; } reply_t;

static void make_reply(reply_t *out, const header_t *request, uint8_t type, uint16_t status,
                       const double *values, uint16_t count, const char *text) {
    header_t h = *request;
    h.type = type; h.status = status; h.count = count; h.reserved = 0;
    memcpy(out->bytes, &h, 24);
    memcpy(out->bytes + 24, values, 8u * count);
    out->length = 24 + 8u * count;
    if (text) { size_t n = strlen(text); memcpy(out->bytes + out->length, text, n); out->length += n; }
}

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

    reply_t reset_reply = {0}, step_reply = {0}, reply;
    uint32_t session = 0, trial = 0, last_sample = 0;
    int have_reset = 0, have_step = 0;
    for (;;) {
        uint8_t in[1500];
        struct sockaddr_in from; socklen_t from_length = sizeof from;
        ssize_t n = recvfrom(s, in, sizeof in, 0, (struct sockaddr *)&from, &from_length);
        header_t h;
        if (n < 24) continue;
        memcpy(&h, in, 24);
        if (memcmp(h.magic, "PILC", 4) != 0) continue;                     /* not for us */
        const reply_t *send = &reply;
        double y[MY];
        if (h.version != 1) {
            double supported = 1;
            make_reply(&reply, &h, 0xFF, 2, &supported, 0, "this plant speaks version 1");
        } else if ((size_t)n < 24 + 8u * h.count) {
            make_reply(&reply, &h, 0xFF, 1, NULL, 0, "count does not fit the length");
        } else if (h.type == 1) {                                           /* HELLO */
            double hello[5] = {1, MU, MY, SAMPLES, NAN};
            make_reply(&reply, &h, 0x81, 0, hello, 5, NULL);
        } else if (h.type == 2) {                                           /* RESET */
            if (have_reset && h.session == session && h.trial == trial) {
                send = &reset_reply;                                        /* a resend: no new reset */
            } else {
                plant_reset(h.trial, y);
                make_reply(&reset_reply, &h, 0x82, 0, y, MY, NULL);
                session = h.session; trial = h.trial; have_reset = 1; have_step = 0;
                send = &reset_reply;
            }
        } else if (h.type == 3) {                                           /* STEP */
            uint32_t expected = have_step ? last_sample + 1 : 0;
            double u[MU];
            if (!have_reset || h.session != session || h.trial != trial) {
                make_reply(&reply, &h, 0xFF, 5, NULL, 0, "STEP for a trial that was not RESET");
            } else if (have_step && h.sample == last_sample) {
                send = &step_reply;                                         /* a resend: never step twice */
            } else if (h.sample != expected) {
                make_reply(&reply, &h, 0xFF, 5, NULL, 0, "STEP out of order");
            } else if (h.sample >= SAMPLES) {
                make_reply(&reply, &h, 0xFF, 6, NULL, 0, "past the trial");
            } else if (h.count != MU) {
                make_reply(&reply, &h, 0xFF, 4, NULL, 0, "wrong number of inputs");
            } else {
                memcpy(u, in + 24, sizeof u);
                if (!isfinite(u[0])) {
                    make_reply(&reply, &h, 0xFF, 7, NULL, 0, "the input must be finite");
                } else {
                    plant_step(u, y);
                    make_reply(&step_reply, &h, 0x83, 0, y, MY, NULL);
                    last_sample = h.sample; have_step = 1;
                    send = &step_reply;
                }
            }
        } else {
            make_reply(&reply, &h, 0xFF, 3, NULL, 0, "unknown request type");
        }
        sendto(s, send->bytes, send->length, 0, (struct sockaddr *)&from, from_length);
    }
}
