// The resident executor's device side: one launch that runs generation after generation, with
// the host out of the loop. Appended to the graph's procedure sources (after dispatcher_queue.cl
// and dispatcher_order.cl); the kernel itself, tf_resident, is written by the host for the graph
// (dispatcher/detail/resident_program.cpp), because it calls each procedure with its own
// arguments.
//
// The launch is generation-synchronous: every work-group runs the carries, then the procedures
// (each as if launched over the whole grid: TF_FOR_EACH_PACKAGE strides over the grid's
// work-items), then one work-item plans the next generation; a grid barrier separates the
// phases. So a generation does exactly what the host's generation loop would have done, and the
// results are the same bit for bit; only the round trips go.
//
// A grid barrier needs every work-group of the launch running at once. Nothing in OpenCL 1.2
// promises that, so the launch first checks it: every group arrives at a start barrier that
// waits a bounded time; if one has not arrived by then, the launch aborts before any work and
// the host runs this part with its generation loop. Once all groups run, they keep running (a
// running work-group is not descheduled for another of the same launch), so the later barriers
// wait without bound.
//
// The host leaves the loop only when the device cannot go on alone: a package deferred (the
// queues must grow), a multi-queue reservation left holes, work was lost, the generation budget
// of the launch is spent (so the host can check deadline and cancel), or nothing is queued.

// The control block's words (TF_RESIDENT_*) are in dispatcher/queue_layout.h.

// How long the start barrier waits for the last group, in polls: long enough for a driver that
// starts groups one after another, short enough that a device that never runs them all at once
// costs a fraction of a second, once.
#define TF_START_POLLS (1u << 20)

inline uint tf_load(__global volatile uint *word) { return atomic_or(word, 0u); }

/// True when every work-group of the launch arrived within the bound; the same answer for all.
inline bool tf_resident_start(__global volatile uint *control, __local uint *verdict) {
    if (get_local_id(0) == 0) {
        const uint groups = get_num_groups(0);
        if (atomic_inc(control + TF_RESIDENT_ARRIVALS) + 1 == groups)
            atomic_cmpxchg(control + TF_RESIDENT_START, 0u, 1u);
        for (uint poll = 0; tf_load(control + TF_RESIDENT_START) == 0u; ++poll)
            if (poll == TF_START_POLLS) atomic_cmpxchg(control + TF_RESIDENT_START, 0u, 2u);
        *verdict = tf_load(control + TF_RESIDENT_START);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    return *verdict == 1u;
}

/// Every work-group waits here for all others; global memory written before is visible after.
inline void tf_grid_sync(__global volatile uint *control) {
    barrier(CLK_GLOBAL_MEM_FENCE | CLK_LOCAL_MEM_FENCE);
    if (get_local_id(0) == 0) {
        const uint epoch = tf_load(control + TF_RESIDENT_BARRIER_EPOCH);
        mem_fence(CLK_GLOBAL_MEM_FENCE);
        if (atomic_inc(control + TF_RESIDENT_BARRIER_COUNT) + 1 == get_num_groups(0)) {
            atomic_xchg(control + TF_RESIDENT_BARRIER_COUNT, 0u);
            mem_fence(CLK_GLOBAL_MEM_FENCE);
            atomic_inc(control + TF_RESIDENT_BARRIER_EPOCH);
        } else {
            while (tf_load(control + TF_RESIDENT_BARRIER_EPOCH) == epoch) {
            }
        }
        mem_fence(CLK_GLOBAL_MEM_FENCE);
    }
    barrier(CLK_GLOBAL_MEM_FENCE | CLK_LOCAL_MEM_FENCE);
}

inline __global volatile uint *tf_set(__global volatile uint *set0, __global volatile uint *set1,
                                      __global volatile uint *set2, uint which) {
    return which == 0 ? set0 : which == 1 ? set1 : set2;
}

inline uint tf_queued(__global volatile uint *counters, uint p) {
    return min(counters[TF_COUNTER(p, TF_COUNTER_HANDED_OUT)], counters[TF_COUNTER(p, TF_COUNTER_VALID_END)]);
}

/// Chooses what each procedure does in the next generation, as the host's loops do: a procedure
/// runs when it has packages and its ancestors drained, and, with priorities, only at the
/// highest level queued; the others carry their packages over. One work-item runs this.
inline void tf_plan_generation(__global volatile uint *control, __global volatile uint *in,
                               __global const uint *plan, uint procedures, uint ordered) {
    uint queuedMask = 0, anyQueued = 0;
    for (uint p = 0; p < procedures; ++p)
        if (tf_queued(in, p) > 0) {
            queuedMask |= 1u << p;
            anyQueued = 1;
        }
    if (!anyQueued) {
        control[TF_RESIDENT_EXIT] = TF_EXIT_DRAINED;
        return;
    }
    int top = INT_MIN;
    for (uint p = 0; p < procedures; ++p) {
        const bool ready = (queuedMask >> p & 1u) && (plan[TF_PLAN_ANCESTORS(p)] & queuedMask) == 0;
        if (ready) top = max(top, (int)plan[TF_PLAN_PRIORITY(p)]);
    }
    uint anyCarry = 0;
    for (uint p = 0; p < procedures; ++p) {
        const bool queued = queuedMask >> p & 1u;
        const bool ready = queued && (plan[TF_PLAN_ANCESTORS(p)] & queuedMask) == 0;
        const bool runs = ready && (!ordered || (int)plan[TF_PLAN_PRIORITY(p)] == top);
        const uint action = runs ? TF_ACTION_RUN : queued ? TF_ACTION_CARRY : TF_ACTION_IDLE;
        control[TF_RESIDENT_ACTION(p)] = action;
        anyCarry |= action == TF_ACTION_CARRY;
    }
    control[TF_RESIDENT_ANY_CARRY] = anyCarry;
}

/// Empties a counter set for the generation that will write it (tf_reset_counters' words).
inline void tf_clear_set(__global volatile uint *set, __global const uint *layout, uint procedures) {
    for (uint p = 0; p < procedures; ++p) TF_CLEAR_COUNTERS(set, p, layout[TF_LAYOUT(p, TF_LAYOUT_CAPACITY)]);
    set[TF_SET_FLAGS(procedures)] = 0;
}

/// After a generation (one work-item): counts what ran, rotates arenas and counter sets, and
/// either plans the next generation or says why the host must take over.
inline void tf_finish_generation(__global volatile uint *control, __global volatile uint *set0,
                                 __global volatile uint *set1, __global volatile uint *set2,
                                 __global const uint *layout, __global const uint *plan, uint procedures,
                                 uint ordered, uint budget) {
    __global volatile uint *in = tf_set(set0, set1, set2, control[TF_RESIDENT_IN_SET]);
    __global volatile uint *out = tf_set(set0, set1, set2, control[TF_RESIDENT_OUT_SET]);
    uint hadWork = 0, needsHost = (out[TF_SET_FLAGS(procedures)] & TF_SET_HAS_HOLES) != 0;
    for (uint p = 0; p < procedures; ++p) {
        const uint deferred = out[TF_COUNTER(p, TF_COUNTER_DEFERRED)];
        needsHost |= deferred > 0 || out[TF_COUNTER(p, TF_COUNTER_FAILED)] > deferred;
        if (control[TF_RESIDENT_ACTION(p)] != TF_ACTION_RUN) continue;
        const uint input = tf_queued(in, p);
        control[TF_RESIDENT_PACKAGES(p, procedures)] += input - min(input, deferred);
        control[TF_RESIDENT_LAUNCHES(p, procedures)] += 1;
        hadWork |= input > 0;
    }
    control[TF_RESIDENT_GENERATIONS] += 1;
    control[TF_RESIDENT_WORKING] += hadWork;
    // The written set is read next; the one read is written after it, from empty.
    const uint consumed = control[TF_RESIDENT_IN_SET];
    control[TF_RESIDENT_IN_SET] = control[TF_RESIDENT_OUT_SET];
    control[TF_RESIDENT_OUT_SET] = control[TF_RESIDENT_SPARE_SET];
    control[TF_RESIDENT_SPARE_SET] = consumed;
    control[TF_RESIDENT_IN_ARENA] ^= 1u;
    if (needsHost) {
        control[TF_RESIDENT_EXIT] = TF_EXIT_HOST;
        return;
    }
    tf_plan_generation(control, out, plan, procedures, ordered);
    if (control[TF_RESIDENT_EXIT] == TF_EXIT_RUNNING && control[TF_RESIDENT_GENERATIONS] >= budget)
        control[TF_RESIDENT_EXIT] = TF_EXIT_BUDGET;
    // The next generation (of this launch or the next) writes this set.
    if (control[TF_RESIDENT_EXIT] == TF_EXIT_RUNNING || control[TF_RESIDENT_EXIT] == TF_EXIT_BUDGET)
        tf_clear_set(tf_set(set0, set1, set2, control[TF_RESIDENT_OUT_SET]), layout, procedures);
}

/// tf_carry_all's copy, striding over the whole grid.
inline void tf_carry_resident(__global const uchar *inArena, __global volatile uint *in, __global uchar *outArena,
                              __global volatile uint *out, __global const uint *layout, uint p) {
    const uint count = tf_queued(in, p);
    const uint bytes = layout[TF_LAYOUT(p, TF_LAYOUT_PACKAGE_BYTES)];
    const ulong offset = tf_offset(layout, p);
    for (uint i = get_global_id(0); i < count; i += get_global_size(0))
        tf_copy_package(inArena + offset + (ulong)i * bytes, outArena + offset + (ulong)i * bytes, bytes);
    if (get_global_id(0) == 0) out[TF_COUNTER(p, TF_COUNTER_HANDED_OUT)] = count;
}

/// Checks, once per device, what the resident launch relies on: all `groups` work-groups run at
/// once, and plain stores of one group are seen by plain loads of another after tf_grid_sync.
/// result[0] counts wrong values read; result[1] is 1 when the start barrier passed.
__kernel void tf_resident_probe(__global volatile uint *control, __global uint *scratch, __global volatile uint *result) {
    __local uint verdict;
    if (!tf_resident_start(control, &verdict)) return;
    if (get_global_id(0) == 0) result[1] = 1;
    const uint items = get_global_size(0);
    for (uint round = 1; round <= 8; ++round) {
        scratch[get_global_id(0)] = round * 2654435761u + get_global_id(0);
        tf_grid_sync(control);
        // Read what the next group wrote.
        const uint other = (get_global_id(0) + get_local_size(0)) % items;
        if (scratch[other] != round * 2654435761u + other) atomic_inc(result);
        tf_grid_sync(control);
    }
}
