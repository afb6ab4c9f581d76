/*
 * insn_count: a QEMU TCG plugin that counts the guest instructions executed between an
 * entry of one function and the next entry of another (the image's `decision_begin` and
 * `decision_end` markers, say), and reports the count per window: number, mean, min, max.
 *
 *   gcc -shared -fPIC -O2 -o libinsn_count.so insn_count.c
 *   qemu-system-arm ... -plugin ./libinsn_count.so,begin=0x8001234,end=0x8001240,out=x.json
 *
 * Arguments: begin=ADDR, end=ADDR (hex or decimal; a Thumb bit is ignored), out=FILE
 * (default: QEMU's log, i.e. stderr), label=NAME (copied into the output).
 * profile=FILE (optional): also writes, per guest instruction address executed inside a
 * window, "ADDR COUNT" lines (hex address, decimal count), for a per-function profile
 * (tools/qemu-insn-plugin/profile.py maps the addresses to symbols). Slower: every
 * instruction then gets a callback.
 * Output: one JSON object {"label", "windows", "mean", "min", "max", "total", "unmatched"}.
 *
 * Every instruction adds 1 to a counter (an inline TCG op, no helper call); the marker
 * instructions get a callback that snapshots it. A window's count therefore covers the
 * instructions from the begin marker's first instruction up to, not including, the end
 * marker's first one: the begin marker's own body (2 instructions in the image) included.
 * QEMU translates guest code deterministically, so the counts are exactly repeatable.
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qemu-plugin-api.h"

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

static uint64_t executed;        /* instructions executed so far */
static uint64_t begin_addr = UINT64_MAX, end_addr = UINT64_MAX;
static uint64_t window_start;
static int inside;
static uint64_t windows, total, min_count = UINT64_MAX, max_count, unmatched;
static const char *out_path;
static const char *label = "window";
static const char *profile_path;

/* One translated guest instruction's count inside windows (profile= only). Translation
 * blocks can be retranslated: entries are kept per address in a growing table. */
struct site {
    uint64_t pc;
    uint64_t count;
};
static struct site *sites;
static size_t n_sites, cap_sites;

static struct site *site_for(uint64_t pc)
{
    /* Linear probe of an open-addressed table keyed by pc (pc 0 is a valid address: keys are
     * stored as pc + 1). */
    if (2 * (n_sites + 1) > cap_sites) {
        size_t cap = cap_sites ? 2 * cap_sites : 4096;
        struct site *t = calloc(cap, sizeof *t);
        if (!t) {
            return NULL;
        }
        for (size_t i = 0; i < cap_sites; i++) {
            if (sites[i].pc) {
                size_t j = (sites[i].pc * 0x9E3779B97F4A7C15ull) & (cap - 1);
                while (t[j].pc) {
                    j = (j + 1) & (cap - 1);
                }
                t[j] = sites[i];
            }
        }
        free(sites);
        sites = t;
        cap_sites = cap;
    }
    uint64_t key = pc + 1;
    size_t j = (key * 0x9E3779B97F4A7C15ull) & (cap_sites - 1);
    while (sites[j].pc && sites[j].pc != key) {
        j = (j + 1) & (cap_sites - 1);
    }
    if (!sites[j].pc) {
        sites[j].pc = key;
        n_sites++;
    }
    return &sites[j];
}

static void on_insn(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    uint64_t pc = (uint64_t)(uintptr_t)udata;
    if (inside) {
        struct site *s = site_for(pc);
        if (s) {
            s->count++;
        }
    }
}

static void on_begin(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (inside) {
        unmatched++; /* a begin without an end: restart the window */
    }
    inside = 1;
    window_start = executed;
}

static void on_end(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (!inside) {
        unmatched++;
        return;
    }
    uint64_t n = executed - window_start;
    inside = 0;
    windows++;
    total += n;
    if (n < min_count) {
        min_count = n;
    }
    if (n > max_count) {
        max_count = n;
    }
}

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        if (pc == begin_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
        if (pc == end_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &executed, 1);
        if (profile_path) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_insn, QEMU_PLUGIN_CB_NO_REGS,
                                                   (void *)(uintptr_t)pc);
        }
    }
}

static void on_qemu_exit(qemu_plugin_id_t id, void *udata)
{
    (void)id;
    (void)udata;
    char buf[512];
    double mean = windows ? (double)total / (double)windows : 0.0;
    snprintf(buf, sizeof buf,
             "{\"label\": \"%s\", \"windows\": %" PRIu64 ", \"mean\": %.1f, \"min\": %" PRIu64
             ", \"max\": %" PRIu64 ", \"total\": %" PRIu64 ", \"unmatched\": %" PRIu64 "}\n",
             label, windows, mean, windows ? min_count : 0, max_count, total, unmatched);
    if (profile_path) {
        FILE *p = fopen(profile_path, "w");
        if (p) {
            for (size_t i = 0; i < cap_sites; i++) {
                if (sites[i].pc) {
                    fprintf(p, "%" PRIx64 " %" PRIu64 "\n", sites[i].pc - 1, sites[i].count);
                }
            }
            fclose(p);
        }
    }
    FILE *f = out_path ? fopen(out_path, "w") : NULL;
    if (f) {
        fputs(buf, f);
        fclose(f);
    } else {
        qemu_plugin_outs(buf);
    }
}

static int parse_addr(const char *text, uint64_t *addr)
{
    char *end = NULL;
    unsigned long long v = strtoull(text, &end, 0);
    if (end == text || *end != '\0') {
        return -1;
    }
    *addr = (uint64_t)v & ~(uint64_t)1; /* Thumb bit */
    return 0;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info,
                                           int argc, char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        int bad = 0;
        if (strncmp(a, "begin=", 6) == 0) {
            bad = parse_addr(a + 6, &begin_addr);
        } else if (strncmp(a, "end=", 4) == 0) {
            bad = parse_addr(a + 4, &end_addr);
        } else if (strncmp(a, "out=", 4) == 0) {
            out_path = a + 4;
        } else if (strncmp(a, "profile=", 8) == 0) {
            profile_path = a + 8;
        } else if (strncmp(a, "label=", 6) == 0) {
            label = a + 6;
        } else {
            bad = 1;
        }
        if (bad) {
            fprintf(stderr, "insn_count: bad argument '%s' (use begin=, end=, out=, label=, profile=)\n", a);
            return -1;
        }
    }
    if (begin_addr == UINT64_MAX || end_addr == UINT64_MAX) {
        fprintf(stderr, "insn_count: begin= and end= are required\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    qemu_plugin_register_atexit_cb(id, on_qemu_exit, NULL);
    return 0;
}
