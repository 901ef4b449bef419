// Build and run: gcc -O3 -mavx2 -funroll-loops scripts/peak-flops.c -o /tmp/peak-flops && /tmp/peak-flops
// Peak f32 throughput of one core without fused multiply-add (the stepper never fuses):
// 12 independent 8-lane accumulators, half multiplied and half added each iteration, so neither
// latency nor the other core limits it. Prints GFLOP/s of one thread.
#include <immintrin.h>
#include <stdio.h>
#include <time.h>
int main(void) {
    __m256 a[12];
    for (int k = 0; k < 12; k++) a[k] = _mm256_set1_ps(1.0f + k * 1e-3f);
    const __m256 m = _mm256_set1_ps(0.999999f), c = _mm256_set1_ps(1e-7f);
    const long iters = 200000000;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (long i = 0; i < iters; i++) {
        for (int k = 0; k < 6; k++) a[k] = _mm256_mul_ps(a[k], m);
        for (int k = 6; k < 12; k++) a[k] = _mm256_add_ps(a[k], c);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
    float sink = 0;
    for (int k = 0; k < 12; k++) sink += a[k][0];
    printf("%.2f GFLOP/s (one thread, 8-lane mul+add, no FMA) [%g]\n", 12.0 * 8 * iters / s / 1e9, sink);
    return 0;
}
