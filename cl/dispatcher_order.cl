// Generic queue kernels of the dispatcher, one program per device: counter reset, carrying
// packages over to the next generation, and the priority partition of tier two. They move
// packages as 32-bit words (package sizes are multiples of 4 bytes).

inline ulong tf_offset(__global const uint *layout, uint procedure) {
    return (ulong)layout[TF_LAYOUT(procedure, TF_LAYOUT_OFFSET_LO)] |
           ((ulong)layout[TF_LAYOUT(procedure, TF_LAYOUT_OFFSET_HI)] << 32);
}

inline uint tf_valid_count(__global const uint *counters, uint procedure) {
    return min(counters[TF_COUNTER(procedure, TF_COUNTER_HANDED_OUT)],
               counters[TF_COUNTER(procedure, TF_COUNTER_VALID_END)]);
}

inline void tf_copy_package(__global const uchar *from, __global uchar *to, uint bytes) {
    __global const uint *source = (__global const uint *)from;
    __global uint *target = (__global uint *)to;
    for (uint word = 0; word < bytes / 4; ++word) target[word] = source[word];
}

/// Empties every queue of an arena: no slots handed out, the valid prefix is the whole capacity.
__kernel void tf_reset_counters(__global uint *counters, __global const uint *layout, const uint procedures) {
    uint p = get_global_id(0);
    if (p >= procedures) return;
    TF_CLEAR_COUNTERS(counters, p, layout[TF_LAYOUT(p, TF_LAYOUT_CAPACITY)]);
    if (p == 0) counters[TF_SET_FLAGS(procedures)] = 0;
}

/// Moves every package of `procedure` from the input arena to the front of its output queue
/// (the procedure waits this generation). It runs right after the reset, before any kernel
/// emits, so the packages land at slot 0; the capacity is that of the input, so they fit.
__kernel void tf_carry_all(__global const uchar *inArena, __global const uint *inCounters,
                           __global uchar *outArena, __global volatile uint *outCounters,
                           __global const uint *layout, const uint procedure) {
    uint count = tf_valid_count(inCounters, procedure);
    uint bytes = layout[TF_LAYOUT(procedure, TF_LAYOUT_PACKAGE_BYTES)];
    ulong offset = tf_offset(layout, procedure);
    for (uint i = get_global_id(0); i < count; i += get_global_size(0))
        tf_copy_package(inArena + offset + (ulong)i * bytes, outArena + offset + (ulong)i * bytes, bytes);
    if (get_global_id(0) == 0) atomic_add(outCounters + TF_COUNTER(procedure, TF_COUNTER_HANDED_OUT), count);
}

/// Splits `procedure`'s queue by priority key: packages whose key reaches `threshold` go to
/// the selection arena (they run now), the others are carried to the output queue.
__kernel void tf_partition(__global const uchar *inArena, __global const uint *inCounters,
                           __global const int *keys, const int threshold,
                           __global uchar *selectedArena, __global volatile uint *selectedCounters,
                           __global uchar *outArena, __global volatile uint *outCounters,
                           __global const uint *layout, const uint procedure) {
    uint count = tf_valid_count(inCounters, procedure);
    uint bytes = layout[TF_LAYOUT(procedure, TF_LAYOUT_PACKAGE_BYTES)];
    ulong offset = tf_offset(layout, procedure);
    for (uint i = get_global_id(0); i < count; i += get_global_size(0)) {
        __global const uchar *package = inArena + offset + (ulong)i * bytes;
        if (keys[i] >= threshold) {
            uint slot = atomic_inc(selectedCounters + TF_COUNTER(procedure, TF_COUNTER_HANDED_OUT));
            tf_copy_package(package, selectedArena + offset + (ulong)slot * bytes, bytes);
        } else {
            uint slot = atomic_inc(outCounters + TF_COUNTER(procedure, TF_COUNTER_HANDED_OUT));
            tf_copy_package(package, outArena + offset + (ulong)slot * bytes, bytes);
        }
    }
}
