/*
 * fmi3_host: a minimal FMI 3.0 Co-Simulation importer, independent of fmpy.
 *
 * Used by tests/test_c_host.py to cross-check fmpy (orchestrator.fmu.cosim.CoSimulation) on the
 * committed FMUs. It loads the binary of an *extracted* FMU with dlopen, resolves the FMI 3.0
 * functions by name, runs one job file and writes CSV to stdout.
 *
 *   fmi3_host <extracted-fmu-dir> <job-file>
 *
 * Build (plain C99, libc + libdl + libm only; the FMI headers come from the FMU's sources/):
 *
 *   cc -std=c99 -Wall -Wextra -pedantic -I <extracted-fmu-dir>/sources \
 *      -o fmi3_host fmi3_host.c -ldl -lm
 *
 * Job file: one directive per line, '#' starts a comment (so no value may contain '#'), blank
 * lines are ignored.
 *
 *   model_identifier <id>        required; the binary is binaries/<platform>/<id>.so
 *   instantiation_token <token>  required; the rest of the line (may contain spaces)
 *   resource_path <path>         optional; default <dir>/resources/ if that directory exists,
 *                                else NULL (FMI 3.0 passes a path, not a URI)
 *   instance_name <name>         optional; default "fmi3_host"
 *   logging on|off               optional; loggingOn of fmi3InstantiateCoSimulation, default on
 *   start_time <t>               optional; default 0
 *   tolerance <rtol>             optional; default: toleranceDefined = false
 *   param <vr> <value>           set in Initialization Mode (parameters, and start values of
 *                                inputs), in the order given
 *   output <vr> [<name>]         a column of the CSV (header <name>, default vr<vr>)
 *   step <dt> <n> [<vr>=<value> ...]
 *                                set the given inputs, then n calls of fmi3DoStep(t, dt); the
 *                                inputs are held over the n steps (and after, until set again)
 *
 * Sequence: fmi3GetVersion (must start with "3."), fmi3InstantiateCoSimulation (eventModeUsed and
 * earlyReturnAllowed false), fmi3EnterInitializationMode(start_time), fmi3SetFloat64 of the params,
 * fmi3ExitInitializationMode, a CSV row, then per step fmi3DoStep and a CSV row, then
 * fmi3Terminate and fmi3FreeInstance. The communication time is accumulated as t += dt, as a
 * Python host does.
 *
 * Output: CSV on stdout, header "time,<outputs>", one row after initialisation and one per step,
 * values printed with %.17g (round-trip exact).
 * Messages of the FMU's logger go to stderr as
 *   [fmu] <instance> <status> <category>: <message>
 * Every FMI status is checked: anything but fmi3OK prints the call that failed and exits non-zero.
 * A DoStep that requests termination or returns early is a failure as well.
 *
 * Exit codes: 0 success, 1 usage, job-file or output error, 2 loading error (dlopen, dlsym, version),
 * 3 an FMI call failed (including instantiation returning NULL).
 */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "fmi3FunctionTypes.h"

#if defined(__x86_64__) && defined(__linux__)
#define FMI3_PLATFORM "x86_64-linux"
#elif defined(__aarch64__) && defined(__linux__)
#define FMI3_PLATFORM "aarch64-linux"
#elif defined(__x86_64__) && defined(__APPLE__)
#define FMI3_PLATFORM "x86_64-darwin"
#elif defined(__aarch64__) && defined(__APPLE__)
#define FMI3_PLATFORM "aarch64-darwin"
#else
#error "unsupported platform"
#endif

#if defined(__APPLE__)
#define FMI3_LIB_EXT ".dylib"
#else
#define FMI3_LIB_EXT ".so"
#endif

#define EXIT_USAGE 1
#define EXIT_LOAD 2
#define EXIT_FMI 3

/* ---------------------------------------------------------------------------------------------
 * Job description
 * ------------------------------------------------------------------------------------------- */

typedef struct {
    fmi3ValueReference vr;
    fmi3Float64 value;
} Assignment;

typedef struct {
    Assignment *items;
    size_t count, capacity;
} AssignmentList;

typedef struct {
    fmi3ValueReference vr;
    char *name;
} Output;

typedef struct {
    fmi3Float64 dt;
    unsigned long n;
    AssignmentList inputs;
    int line;
} StepBlock;

typedef struct {
    char *model_identifier;
    char *instantiation_token;
    char *resource_path;
    char *instance_name;
    int logging;
    fmi3Float64 start_time;
    int tolerance_defined;
    fmi3Float64 tolerance;
    AssignmentList params;
    Output *outputs;
    size_t n_outputs, cap_outputs;
    StepBlock *steps;
    size_t n_steps, cap_steps;
} Job;

static const char *job_path = "";

static void *xrealloc(void *p, size_t size) {
    void *q = realloc(p, size);
    if (!q) {
        fprintf(stderr, "fmi3_host: out of memory\n");
        exit(EXIT_USAGE);
    }
    return q;
}

static char *xstrdup(const char *s) {
    size_t n = strlen(s) + 1;
    char *d = xrealloc(NULL, n);
    memcpy(d, s, n);
    return d;
}

static void job_error(int line, const char *what, const char *detail) {
    fprintf(stderr, "fmi3_host: %s:%d: %s%s%s\n", job_path, line, what, detail ? ": " : "",
            detail ? detail : "");
    exit(EXIT_USAGE);
}

static void push_assignment(AssignmentList *list, fmi3ValueReference vr, fmi3Float64 value) {
    if (list->count == list->capacity) {
        list->capacity = list->capacity ? 2 * list->capacity : 16;
        list->items = xrealloc(list->items, list->capacity * sizeof *list->items);
    }
    list->items[list->count].vr = vr;
    list->items[list->count].value = value;
    list->count++;
}

static fmi3Float64 parse_double(const char *s, int line, const char *what) {
    char *end;
    double v;
    if (!s || !*s) job_error(line, "missing value for", what);
    errno = 0;
    v = strtod(s, &end);
    if (*end != '\0' || errno == ERANGE) job_error(line, "not a number", s);
    return v;
}

static fmi3ValueReference parse_vr(const char *s, int line) {
    char *end;
    unsigned long v;
    if (!s || !*s) job_error(line, "missing value reference", NULL);
    if (*s == '-') job_error(line, "not a value reference", s);
    errno = 0;
    v = strtoul(s, &end, 10);
    if (*end != '\0' || errno == ERANGE || v > 0xFFFFFFFFUL) job_error(line, "not a value reference", s);
    return (fmi3ValueReference)v;
}

/* Trim leading and trailing white space in place. */
static char *trim(char *s) {
    char *e;
    while (*s == ' ' || *s == '\t') s++;
    e = s + strlen(s);
    while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\n' || e[-1] == '\r')) *--e = '\0';
    return s;
}

static void read_job(const char *path, Job *job) {
    FILE *f = fopen(path, "r");
    char *buf = NULL;
    size_t cap = 0;
    int line = 0;
    const char *sep = " \t";

    if (!f) {
        fprintf(stderr, "fmi3_host: cannot open job file %s: %s\n", path, strerror(errno));
        exit(EXIT_USAGE);
    }
    memset(job, 0, sizeof *job);
    job->logging = 1;

    while (getline(&buf, &cap, f) != -1) {
        char *s, *key, *rest, *hash;
        line++;
        hash = strchr(buf, '#');
        if (hash) *hash = '\0';
        s = trim(buf);
        if (!*s) continue;
        key = s;
        rest = s + strcspn(s, sep);
        if (*rest) *rest++ = '\0';
        rest = trim(rest);

        if (strcmp(key, "model_identifier") == 0) {
            if (!*rest) job_error(line, "missing model identifier", NULL);
            job->model_identifier = xstrdup(rest);
        } else if (strcmp(key, "instantiation_token") == 0) {
            if (!*rest) job_error(line, "missing instantiation token", NULL);
            job->instantiation_token = xstrdup(rest);
        } else if (strcmp(key, "resource_path") == 0) {
            if (!*rest) job_error(line, "missing resource path", NULL);
            job->resource_path = xstrdup(rest);
        } else if (strcmp(key, "instance_name") == 0) {
            if (!*rest) job_error(line, "missing instance name", NULL);
            job->instance_name = xstrdup(rest);
        } else if (strcmp(key, "logging") == 0) {
            if (strcmp(rest, "on") == 0) job->logging = 1;
            else if (strcmp(rest, "off") == 0) job->logging = 0;
            else job_error(line, "logging must be on or off", rest);
        } else if (strcmp(key, "start_time") == 0) {
            job->start_time = parse_double(rest, line, "start_time");
        } else if (strcmp(key, "tolerance") == 0) {
            job->tolerance = parse_double(rest, line, "tolerance");
            job->tolerance_defined = 1;
        } else if (strcmp(key, "param") == 0) {
            char *vr = strtok(rest, sep);
            char *value = strtok(NULL, sep);
            if (strtok(NULL, sep)) job_error(line, "param takes <vr> <value>", NULL);
            push_assignment(&job->params, parse_vr(vr, line), parse_double(value, line, "param"));
        } else if (strcmp(key, "output") == 0) {
            char *vr = strtok(rest, sep);
            char *name = strtok(NULL, sep);
            char label[32];
            if (strtok(NULL, sep)) job_error(line, "output takes <vr> [<name>]", NULL);
            if (job->n_outputs == job->cap_outputs) {
                job->cap_outputs = job->cap_outputs ? 2 * job->cap_outputs : 16;
                job->outputs = xrealloc(job->outputs, job->cap_outputs * sizeof *job->outputs);
            }
            job->outputs[job->n_outputs].vr = parse_vr(vr, line);
            if (!name) {
                snprintf(label, sizeof label, "vr%lu", (unsigned long)job->outputs[job->n_outputs].vr);
                name = label;
            }
            job->outputs[job->n_outputs].name = xstrdup(name);
            job->n_outputs++;
        } else if (strcmp(key, "step") == 0) {
            StepBlock block;
            char *dt = strtok(rest, sep);
            char *n = strtok(NULL, sep);
            char *item, *end;
            memset(&block, 0, sizeof block);
            block.line = line;
            block.dt = parse_double(dt, line, "step size");
            if (!(block.dt > 0.0)) job_error(line, "step size must be > 0", dt);
            if (!n || *n == '-') job_error(line, "step takes <dt> <n> [<vr>=<value> ...]", NULL);
            errno = 0;
            block.n = strtoul(n, &end, 10);
            if (*end != '\0' || errno == ERANGE) job_error(line, "not a step count", n);
            while ((item = strtok(NULL, sep)) != NULL) {
                char *eq = strchr(item, '=');
                if (!eq) job_error(line, "inputs are written <vr>=<value>", item);
                *eq = '\0';
                push_assignment(&block.inputs, parse_vr(item, line), parse_double(eq + 1, line, item));
            }
            if (job->n_steps == job->cap_steps) {
                job->cap_steps = job->cap_steps ? 2 * job->cap_steps : 64;
                job->steps = xrealloc(job->steps, job->cap_steps * sizeof *job->steps);
            }
            job->steps[job->n_steps++] = block;
        } else {
            job_error(line, "unknown directive", key);
        }
    }
    free(buf);
    fclose(f);
    if (!job->model_identifier) job_error(line, "no model_identifier line", NULL);
    if (!job->instantiation_token) job_error(line, "no instantiation_token line", NULL);
    if (!job->instance_name) job->instance_name = xstrdup("fmi3_host");
}

static void free_job(Job *job) {
    size_t i;
    free(job->model_identifier);
    free(job->instantiation_token);
    free(job->resource_path);
    free(job->instance_name);
    free(job->params.items);
    for (i = 0; i < job->n_outputs; i++) free(job->outputs[i].name);
    free(job->outputs);
    for (i = 0; i < job->n_steps; i++) free(job->steps[i].inputs.items);
    free(job->steps);
}

/* ---------------------------------------------------------------------------------------------
 * The FMU
 * ------------------------------------------------------------------------------------------- */

typedef struct {
    void *library;
    fmi3GetVersionTYPE *getVersion;
    fmi3InstantiateCoSimulationTYPE *instantiateCoSimulation;
    fmi3EnterInitializationModeTYPE *enterInitializationMode;
    fmi3ExitInitializationModeTYPE *exitInitializationMode;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3DoStepTYPE *doStep;
    fmi3TerminateTYPE *terminate;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3Instance instance;
} FMU;

static FMU fmu;
static unsigned long n_log_messages;

/* Everything main allocates, released by cleanup() on every exit path (atexit). */
static Job job;
static char *default_resources;
static fmi3ValueReference *vrs;
static fmi3Float64 *values;

static const char *status_name(fmi3Status status) {
    switch (status) {
    case fmi3OK: return "fmi3OK";
    case fmi3Warning: return "fmi3Warning";
    case fmi3Discard: return "fmi3Discard";
    case fmi3Error: return "fmi3Error";
    case fmi3Fatal: return "fmi3Fatal";
    }
    return "(unknown status)";
}

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message) {
    n_log_messages++;
    fprintf(stderr, "[fmu] %s %s %s: %s\n", env ? (const char *)env : "?", status_name(status),
            category ? category : "(no category)", message ? message : "(no message)");
}

/* Free the instance (if any) and unload the library; idempotent, also run by cleanup() at exit. */
static void unload(void) {
    if (fmu.instance && fmu.freeInstance) fmu.freeInstance(fmu.instance);
    fmu.instance = NULL;
    if (fmu.library) dlclose(fmu.library);
    fmu.library = NULL;
}

static void fail_call(const char *call, fmi3Status status, fmi3Float64 time) {
    fprintf(stderr, "fmi3_host: %s failed: %s at t = %.17g\n", call, status_name(status), time);
    exit(EXIT_FMI);
}

#define CHECK(call, expr, time)                                                                    \
    do {                                                                                           \
        fmi3Status status_ = (expr);                                                               \
        if (status_ != fmi3OK) fail_call(call, status_, time);                                     \
    } while (0)

static void resolve(void *target, size_t size, const char *name) {
    void *symbol;
    dlerror();
    symbol = dlsym(fmu.library, name);
    if (!symbol) {
        const char *err = dlerror();
        fprintf(stderr, "fmi3_host: %s not exported by the FMU: %s\n", name, err ? err : "NULL symbol");
        exit(EXIT_LOAD);
    }
    /* POSIX guarantees that a data pointer from dlsym can hold a function address; copy the bits
     * rather than cast, which ISO C leaves undefined. */
    memcpy(target, &symbol, size);
}

#define RESOLVE(field, name)                                                                       \
    do {                                                                                           \
        typedef char size_check_##field[sizeof(fmu.field) == sizeof(void *) ? 1 : -1];             \
        (void)sizeof(size_check_##field);                                                          \
        resolve(&fmu.field, sizeof(fmu.field), name);                                              \
    } while (0)

static void load(const char *dir, const char *model_identifier) {
    size_t len = strlen(dir) + strlen(model_identifier) + sizeof("/binaries/" FMI3_PLATFORM "/" FMI3_LIB_EXT);
    char *path = xrealloc(NULL, len);
    const char *version;

    snprintf(path, len, "%s/binaries/%s/%s%s", dir, FMI3_PLATFORM, model_identifier, FMI3_LIB_EXT);
    fmu.library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!fmu.library) {
        fprintf(stderr, "fmi3_host: cannot load %s: %s\n", path, dlerror());
        free(path);
        exit(EXIT_LOAD);
    }
    free(path);

    RESOLVE(getVersion, "fmi3GetVersion");
    RESOLVE(instantiateCoSimulation, "fmi3InstantiateCoSimulation");
    RESOLVE(enterInitializationMode, "fmi3EnterInitializationMode");
    RESOLVE(exitInitializationMode, "fmi3ExitInitializationMode");
    RESOLVE(setFloat64, "fmi3SetFloat64");
    RESOLVE(getFloat64, "fmi3GetFloat64");
    RESOLVE(doStep, "fmi3DoStep");
    RESOLVE(terminate, "fmi3Terminate");
    RESOLVE(freeInstance, "fmi3FreeInstance");

    version = fmu.getVersion();
    if (!version || strncmp(version, "3.", 2) != 0) {
        fprintf(stderr, "fmi3_host: fmi3GetVersion returned %s, expected 3.x\n", version ? version : "NULL");
        exit(EXIT_LOAD);
    }
}

static void set_all(const AssignmentList *list, const char *call, fmi3Float64 time) {
    size_t i;
    for (i = 0; i < list->count; i++) {
        /* One call per variable, so a failure names the value reference. */
        fmi3Status status = fmu.setFloat64(fmu.instance, &list->items[i].vr, 1, &list->items[i].value, 1);
        if (status != fmi3OK) {
            char what[96];
            snprintf(what, sizeof what, "%s (fmi3SetFloat64 of vr %lu = %.17g)", call,
                     (unsigned long)list->items[i].vr, list->items[i].value);
            fail_call(what, status, time);
        }
    }
}

/* One CSV row: time, then the outputs of the job. */
static void write_row(fmi3Float64 time) {
    size_t i;
    if (job.n_outputs)
        CHECK("fmi3GetFloat64", fmu.getFloat64(fmu.instance, vrs, job.n_outputs, values, job.n_outputs), time);
    printf("%.17g", time);
    for (i = 0; i < job.n_outputs; i++) printf(",%.17g", values[i]);
    putchar('\n');
}

static void cleanup(void) {
    unload();
    free(vrs);
    free(values);
    free(default_resources);
    free_job(&job);
    vrs = NULL;
    values = NULL;
    default_resources = NULL;
    memset(&job, 0, sizeof job);
}

int main(int argc, char **argv) {
    const char *dir;
    const char *resource_path;
    fmi3Float64 time;
    size_t i;
    unsigned long k;
    struct stat st;

    atexit(cleanup);
    if (argc != 3) {
        fprintf(stderr, "usage: %s <extracted-fmu-dir> <job-file>\n", argv[0]);
        return EXIT_USAGE;
    }
    dir = argv[1];
    job_path = argv[2];
    read_job(job_path, &job);

    resource_path = job.resource_path;
    if (!resource_path) {
        size_t len = strlen(dir) + sizeof("/resources/");
        default_resources = xrealloc(NULL, len);
        snprintf(default_resources, len, "%s/resources/", dir);
        if (stat(default_resources, &st) == 0 && S_ISDIR(st.st_mode)) resource_path = default_resources;
    }

    load(dir, job.model_identifier);

    fmu.instance = fmu.instantiateCoSimulation(job.instance_name, job.instantiation_token, resource_path,
                                               fmi3False, job.logging ? fmi3True : fmi3False,
                                               fmi3False, fmi3False, NULL, 0,
                                               (fmi3InstanceEnvironment)job.instance_name, log_message, NULL);
    if (!fmu.instance) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL (instantiation token \"%s\"); "
                        "the FMU logged %lu message(s)\n", job.instantiation_token, n_log_messages);
        return EXIT_FMI;
    }

    time = job.start_time;
    CHECK("fmi3EnterInitializationMode",
          fmu.enterInitializationMode(fmu.instance, job.tolerance_defined ? fmi3True : fmi3False,
                                      job.tolerance, time, fmi3False, 0.0), time);
    set_all(&job.params, "initialisation", time);
    CHECK("fmi3ExitInitializationMode", fmu.exitInitializationMode(fmu.instance), time);

    vrs = xrealloc(NULL, (job.n_outputs ? job.n_outputs : 1) * sizeof *vrs);
    values = xrealloc(NULL, (job.n_outputs ? job.n_outputs : 1) * sizeof *values);
    for (i = 0; i < job.n_outputs; i++) vrs[i] = job.outputs[i].vr;

    printf("time");
    for (i = 0; i < job.n_outputs; i++) printf(",%s", job.outputs[i].name);
    putchar('\n');
    write_row(time);

    for (i = 0; i < job.n_steps; i++) {
        const StepBlock *block = &job.steps[i];
        char where[48];
        snprintf(where, sizeof where, "step (job line %d)", block->line);
        set_all(&block->inputs, where, time);
        for (k = 0; k < block->n; k++) {
            fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
            fmi3Float64 last = time;
            CHECK("fmi3DoStep",
                  fmu.doStep(fmu.instance, time, block->dt, fmi3True, &event, &terminate, &early, &last), time);
            if (terminate || early) {
                fprintf(stderr, "fmi3_host: fmi3DoStep at t = %.17g %s (last successful time %.17g)\n", time,
                        terminate ? "asked to terminate the simulation" : "returned early", last);
                return EXIT_FMI;
            }
            time += block->dt;
            write_row(time);
        }
    }
    if (fflush(stdout) != 0) {
        fprintf(stderr, "fmi3_host: writing the CSV failed: %s\n", strerror(errno));
        return EXIT_USAGE;
    }

    CHECK("fmi3Terminate", fmu.terminate(fmu.instance), time);
    unload();
    if (n_log_messages) fprintf(stderr, "fmi3_host: the FMU logged %lu message(s)\n", n_log_messages);
    return 0;
}
