/* The bulk decoder (host/csrc/fastdecode.c, included after its generated constants) as a
 * program, for running it under AddressSanitizer and UndefinedBehaviorSanitizer
 * (tests/test_sanitizers.py). Each argument is a log file; for each it prints one line:
 * the counters in nh_counters order, then the spike count and a checksum of the spikes. */
#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv) {
    for (int a = 1; a < argc; a++) {
        FILE *f = fopen(argv[a], "rb");
        if (!f) { perror(argv[a]); return 2; }
        fseek(f, 0, SEEK_END);
        long n = ftell(f);
        fseek(f, 0, SEEK_SET);
        uint8_t *data = malloc(n > 0 ? (size_t)n : 1);
        if (n > 0 && fread(data, 1, (size_t)n, f) != (size_t)n) { perror(argv[a]); return 2; }
        fclose(f);
        int64_t capacity = 16, hello_capacity = 1, got;
        nh_counters c;
        for (;;) { /* start small, so that the out-of-capacity paths run too */
            int32_t *session = malloc(capacity * sizeof *session);
            int32_t *neuron = malloc(capacity * sizeof *neuron);
            int64_t *tick = malloc(capacity * sizeof *tick);
            int64_t *runs = malloc(4 * hello_capacity * sizeof *runs);
            got = nh_decode_log(data, n, session, neuron, tick, capacity, runs, hello_capacity,
                                &c);
            uint64_t sum = 0;
            for (int64_t i = 0; i < got; i++)
                sum = sum * 1000003u + (uint64_t)session[i] * 7919u + (uint64_t)neuron[i] * 31u +
                      (uint64_t)tick[i];
            free(session); free(neuron); free(tick); free(runs);
            if (got == -1) { capacity *= 4; continue; }
            if (got == -2) { hello_capacity *= 2; continue; }
            const int64_t *v = (const int64_t *)&c;
            for (size_t k = 0; k < sizeof c / sizeof(int64_t); k++) printf("%lld ", (long long)v[k]);
            printf("%lld %llu\n", (long long)got, (unsigned long long)sum);
            break;
        }
        free(data);
    }
    return 0;
}
