/* bench/rhs_cost.c: n x 5 Model Exchange right-hand sides (fmi3SetContinuousStates + fmi3GetContinuousStateDerivatives)
 * of an extracted FMU at a state dumped by bench/rhs_cost.py; prints the best and mean thread CPU time per
 * evaluation. Usage: rhs_cost <binary .so> <instantiation token> <state file> <n> */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi3Functions.h"
static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m) { (void)e; (void)s; (void)c; (void)m; }
#define SYM(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }
int main(int argc, char** argv) {
    void* lib = dlopen(argv[1], RTLD_NOW); if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    const char* token = argv[2]; FILE* f = fopen(argv[3], "r"); long n = atol(argv[4]);
    SYM(fmi3InstantiateModelExchangeTYPE*, fmi3InstantiateModelExchange)
    SYM(fmi3EnterInitializationModeTYPE*, fmi3EnterInitializationMode)
    SYM(fmi3ExitInitializationModeTYPE*, fmi3ExitInitializationMode)
    SYM(fmi3EnterContinuousTimeModeTYPE*, fmi3EnterContinuousTimeMode)
    SYM(fmi3SetFloat64TYPE*, fmi3SetFloat64)
    SYM(fmi3SetContinuousStatesTYPE*, fmi3SetContinuousStates)
    SYM(fmi3GetContinuousStateDerivativesTYPE*, fmi3GetContinuousStateDerivatives)
    fmi3Instance m = fmi3InstantiateModelExchange("loop", token, NULL, fmi3False, fmi3False, NULL, logger);
    if (!m) return 3;
    fmi3EnterInitializationMode(m, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    int k; unsigned vr; double v;
    if (fscanf(f, "%d", &k) != 1) return 1;
    for (int i = 0; i < k; i++) { if (fscanf(f, "%u %lf", &vr, &v) != 2) return 1; fmi3SetFloat64(m, &vr, 1, &v, 1); }
    fmi3ExitInitializationMode(m); fmi3EnterContinuousTimeMode(m);
    if (fscanf(f, "%d", &k) != 1) return 1;
    for (int i = 0; i < k; i++) { if (fscanf(f, "%u %lf", &vr, &v) != 2) return 1; fmi3SetFloat64(m, &vr, 1, &v, 1); }
    int nx; if (fscanf(f, "%d", &nx) != 1) return 1;
    double* x = malloc(nx * sizeof(double)); double* dx = malloc(nx * sizeof(double));
    for (int i = 0; i < nx; i++) if (fscanf(f, "%lf", &x[i]) != 1) return 1;
    struct timespec t0, t1; double best = 1e30, sum = 0;
    for (int r = 0; r < 5; r++) {
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
        for (long i = 0; i < n; i++) { fmi3SetContinuousStates(m, x, nx); fmi3GetContinuousStateDerivatives(m, dx, nx); }
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
        double us = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / (n ? n : 1);
        if (us < best) best = us; sum += us;
    }
    double mx = 0; for (int i = 0; i < nx; i++) mx += dx[i] * dx[i];
    printf("%ld evaluations x5: best %.2f us, mean %.2f us CPU per evaluation (|dx|^2 %.17g)\n", n, best, sum / 5, mx);
    return 0;
}
