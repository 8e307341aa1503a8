// Device side of the tierflow dispatcher: prepended to every procedure's source.
//
// A procedure kernel starts with TF_PROCEDURE_PARAMS and opens its context with TF_CONTEXT:
//
//   __kernel void countdown(TF_PROCEDURE_PARAMS, __global uint *visits) {
//       TF_CONTEXT(tf);
//       TF_FOR_EACH_PACKAGE(tf, i) {
//           Countdown package = *(__global const Countdown *)tf_package(&tf, i);
//           uint base;
//           if (package.n > 0 && !tf_reserve(&tf, TF_PROC_countdown, 2, &base)) {
//               tf_defer(&tf, i);   // the queue is full: run this package again later
//               continue;
//           }
//           ... work with side effects only after the reservation succeeded ...
//           *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base) = child;
//       }
//   }
//
// Queues. Every procedure owns one region of each queue arena (byte offset, capacity, package
// size in the layout table); the kernel reads its packages from the input arena and appends
// packages for any procedure to the output arena. The package count lives in device memory, so
// the dispatcher can enqueue the next generation before it knows the count.
//
// Overflow. A reservation is one atomic_add. If it would pass the capacity it fails, records
// the smallest failing start (so the slots before it stay a dense prefix) and the demand, and
// the package defers itself: its record is copied to a deferred buffer sized so that it cannot
// overflow. The dispatcher then grows the queues and feeds the deferred packages back, so no
// package is lost or run twice. Rules: reserve before any side effect, one reservation call per
// package and generation, and tf_defer after a failed one (a failure without a deferral is
// lost work: the run ends with outcome lost-work, naming the procedure and generation).
//
// Several queues. A package that emits to several procedures reserves in all of them with one
// call, tf_reserve_many (or tf_reserve2), which succeeds in all or fails as a whole. Slots it
// won in the queues that had room cannot be given back (others reserved behind them), so they
// become holes: marked in the output set's hole bitmap, they freeze the generations enqueued
// behind this one (those run nothing), and the dispatcher compacts them away when it merges
// the deferred packages back. Two separate tf_reserve calls would leave such holes unmarked,
// holding stale records that run again.
//
// Deferred counters: one uint per procedure, the slot index into its deferred-record buffer,
// counting since the dispatcher last merged.
// The counter and layout blocks (which word means what) are dispatcher/queue_layout.h,
// prepended to this file.

#ifndef TF_PROCEDURE_COUNT
#define TF_PROCEDURE_COUNT 1
#endif

#define TF_PROCEDURE_PARAMS                                                                      \
    __global const uchar *tf_in_arena, __global const uint *tf_in_counters,                      \
        __global uchar *tf_out_arena, __global volatile uint *tf_out_counters,                   \
        __global const uint *tf_layout, __global uchar *tf_deferred,                             \
        __global volatile uint *tf_deferred_count, const uint tf_procedure,                      \
        __global uint *tf_spare_counters, const uint tf_reset_spare

typedef struct {
    __global const uchar *in;  // this procedure's input packages
    uint count;                // how many of them are valid
    uint packageBytes;
    __global uchar *outArena;
    __global volatile uint *outCounters;
    __global const uint *layout;
    __global uchar *deferred;
    __global volatile uint *deferredCount;
    uint procedure;
} tf_context;

inline ulong tf_region_offset(__global const uint *layout, uint procedure) {
    return (ulong)layout[TF_LAYOUT(procedure, TF_LAYOUT_OFFSET_LO)] |
           ((ulong)layout[TF_LAYOUT(procedure, TF_LAYOUT_OFFSET_HI)] << 32);
}

inline tf_context tf_make_context(__global const uchar *inArena, __global const uint *inCounters,
                                  __global uchar *outArena, __global volatile uint *outCounters,
                                  __global const uint *layout, __global uchar *deferred,
                                  __global volatile uint *deferredCount, uint procedure) {
    tf_context tf;
    tf.in = inArena + tf_region_offset(layout, procedure);
    tf.count = min(inCounters[TF_COUNTER(procedure, TF_COUNTER_HANDED_OUT)],
                   inCounters[TF_COUNTER(procedure, TF_COUNTER_VALID_END)]);
    tf.packageBytes = layout[TF_LAYOUT(procedure, TF_LAYOUT_PACKAGE_BYTES)];
    tf.outArena = outArena;
    tf.outCounters = outCounters;
    tf.layout = layout;
    tf.deferred = deferred;
    tf.deferredCount = deferredCount + procedure;
    tf.procedure = procedure;
    if (inCounters[TF_SET_FLAGS(TF_PROCEDURE_COUNT)] != 0) {
        // The generation that wrote this input left holes (or was itself frozen): run nothing,
        // and pass the freeze on to the generations behind, until the dispatcher compacts.
        tf.count = 0;
        if (get_global_id(0) == 0) atomic_or(outCounters + TF_SET_FLAGS(TF_PROCEDURE_COUNT), TF_SET_FROZEN);
    }
    return tf;
}

// One launch per generation also empties the counter set the next generation will write (the
// set nobody reads or writes now), which spares the dispatcher a reset launch per generation.
inline void tf_reset_spare_counters(__global uint *spare, __global const uint *layout, uint reset) {
    if (!reset) return;
    for (uint p = get_global_id(0); p < TF_PROCEDURE_COUNT; p += get_global_size(0)) {
        TF_CLEAR_COUNTERS(spare, p, layout[TF_LAYOUT(p, TF_LAYOUT_CAPACITY)]);
    }
    if (get_global_id(0) == 0) spare[TF_SET_FLAGS(TF_PROCEDURE_COUNT)] = 0;
}

#define TF_CONTEXT(tf)                                                                           \
    tf_reset_spare_counters(tf_spare_counters, tf_layout, tf_reset_spare);                       \
    tf_context tf = tf_make_context(tf_in_arena, tf_in_counters, tf_out_arena, tf_out_counters,  \
                                    tf_layout, tf_deferred, tf_deferred_count, tf_procedure)

/// One work-item per package: work-items stride over the packages, whatever the launch size.
#define TF_FOR_EACH_PACKAGE(tf, i)                                                               \
    for (uint i = get_global_id(0); i < (tf).count; i += get_global_size(0))
/// One work-group per package: groups stride over the packages; the trip count is uniform
/// within a group, so barriers inside the loop are legal.
#define TF_FOR_EACH_GROUP_PACKAGE(tf, i)                                                         \
    for (uint i = get_group_id(0); i < (tf).count; i += get_num_groups(0))

inline __global const uchar *tf_package(const tf_context *tf, uint index) {
    return tf->in + (ulong)index * tf->packageBytes;
}

/// The value a failed reservation leaves in its base.
#define TF_NO_SLOT 0xffffffffu

/// One queue's part of a reservation: one atomic_add; on failure it records the demand and
/// lowers the valid end, as the header says.
inline bool tf_take_slots(const tf_context *tf, uint target, uint n, uint *base) {
    __global volatile uint *counter = tf->outCounters + TF_COUNTER(target, 0);
    uint capacity = tf->layout[TF_LAYOUT(target, TF_LAYOUT_CAPACITY)];
    uint start = atomic_add(counter + TF_COUNTER_HANDED_OUT, n);
    if (start <= capacity && n <= capacity - start) {
        *base = start;
        return true;
    }
    *base = TF_NO_SLOT;
    atomic_min(counter + TF_COUNTER_VALID_END, start);
    atomic_add(counter + TF_COUNTER_DEMAND, n);
    return false;
}

/// Marks slots [start, start + n) of `target`'s output queue as a hole the dispatcher skips.
inline void tf_leave_hole(const tf_context *tf, uint target, uint start, uint n) {
    __global volatile uint *counters = tf->outCounters;
    atomic_add(counters + TF_COUNTER(target, TF_COUNTER_HOLES), n);
    atomic_or(counters + TF_SET_FLAGS(TF_PROCEDURE_COUNT), TF_SET_HAS_HOLES);
    __global volatile uint *bitmap = counters + tf->layout[TF_LAYOUT(target, TF_LAYOUT_HOLE_WORD)];
    uint end = start + n;  // no overflow: the slots fitted below the capacity
    for (uint slot = start; slot < end;) {
        uint first = slot % 32, bits = min(32u - first, end - slot);
        uint mask = (bits == 32u ? 0xffffffffu : ((1u << bits) - 1u)) << first;
        atomic_or(bitmap + slot / 32, mask);
        slot += bits;
    }
}

/// Reserves counts[j] consecutive slots in the output queue of procedure targets[j], for every
/// j < k, all or none. True when all fit: bases[j] is then the first slot of targets[j]. False
/// when any queue was full: the package must tf_defer and emit nothing (every base is then
/// TF_NO_SLOT or a hole). A count of 0 reserves nothing and always fits.
inline bool tf_reserve_many(const tf_context *tf, uint k, const uint *targets, const uint *counts, uint *bases) {
    bool all = true;
    for (uint j = 0; j < k; ++j) {
        bases[j] = 0;
        if (counts[j] > 0 && !tf_take_slots(tf, targets[j], counts[j], &bases[j])) all = false;
    }
    if (all) return true;
    for (uint j = 0; j < k; ++j)
        if (counts[j] > 0 && bases[j] != TF_NO_SLOT) {
            tf_leave_hole(tf, targets[j], bases[j], counts[j]);
            bases[j] = TF_NO_SLOT;
        }
    atomic_inc(tf->outCounters + TF_COUNTER(tf->procedure, TF_COUNTER_FAILED));
    return false;
}

/// Reserves `n` consecutive slots in `target`'s output queue; false when they do not fit.
inline bool tf_reserve(const tf_context *tf, uint target, uint n, uint *base) {
    return tf_reserve_many(tf, 1, &target, &n, base);
}

/// Two queues at once, all or none (tf_reserve_many).
inline bool tf_reserve2(const tf_context *tf, uint targetA, uint nA, uint *baseA, uint targetB, uint nB,
                        uint *baseB) {
    uint targets[2] = {targetA, targetB}, counts[2] = {nA, nB}, bases[2];
    bool reserved = tf_reserve_many(tf, 2, targets, counts, bases);
    *baseA = bases[0];
    *baseB = bases[1];
    return reserved;
}

/// The address of a reserved slot; cast it to the target's package type.
inline __global uchar *tf_slot(const tf_context *tf, uint target, uint index) {
    return tf->outArena + tf_region_offset(tf->layout, target) +
           (ulong)index * tf->layout[TF_LAYOUT(target, TF_LAYOUT_PACKAGE_BYTES)];
}

/// Hands package `index` back to the dispatcher to run again after the queues grew.
inline void tf_defer(const tf_context *tf, uint index) {
    uint slot = atomic_inc(tf->deferredCount);
    atomic_inc(tf->outCounters + TF_COUNTER(tf->procedure, TF_COUNTER_DEFERRED));
    __global const uint *from = (__global const uint *)tf_package(tf, index);
    __global uint *to = (__global uint *)(tf->deferred + (ulong)slot * tf->packageBytes);
    for (uint word = 0; word < tf->packageBytes / 4; ++word) to[word] = from[word];
}

/// Work-group forms: every work-item of the group calls them with the same arguments; one
/// reserves (or defers) for all, so emission is aggregated per group. `scratch` is a
/// __local uint[2] the kernel declares.
inline bool tf_reserve_group(const tf_context *tf, uint target, uint n, uint *base, __local uint *scratch) {
    barrier(CLK_LOCAL_MEM_FENCE);
    if (get_local_id(0) == 0) {
        uint start;
        scratch[0] = tf_reserve(tf, target, n, &start) ? 1u : 0u;
        scratch[1] = start;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    *base = scratch[1];
    return scratch[0] != 0;
}

/// Two queues at once for a work-group (tf_reserve2); `scratch` is a __local uint[3].
inline bool tf_reserve2_group(const tf_context *tf, uint targetA, uint nA, uint *baseA, uint targetB, uint nB,
                              uint *baseB, __local uint *scratch) {
    barrier(CLK_LOCAL_MEM_FENCE);
    if (get_local_id(0) == 0) {
        uint a, b;
        scratch[0] = tf_reserve2(tf, targetA, nA, &a, targetB, nB, &b) ? 1u : 0u;
        scratch[1] = a;
        scratch[2] = b;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    *baseA = scratch[1];
    *baseB = scratch[2];
    return scratch[0] != 0;
}

inline void tf_defer_group(const tf_context *tf, uint index, __local uint *scratch) {
    barrier(CLK_LOCAL_MEM_FENCE);
    if (get_local_id(0) == 0) {
        scratch[0] = atomic_inc(tf->deferredCount);
        atomic_inc(tf->outCounters + TF_COUNTER(tf->procedure, TF_COUNTER_DEFERRED));
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    __global const uint *from = (__global const uint *)tf_package(tf, index);
    __global uint *to = (__global uint *)(tf->deferred + (ulong)scratch[0] * tf->packageBytes);
    for (uint word = get_local_id(0); word < tf->packageBytes / 4; word += get_local_size(0)) to[word] = from[word];
    barrier(CLK_LOCAL_MEM_FENCE);
}
