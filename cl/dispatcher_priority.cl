// Tier two: appended after a procedure's own source when it names a priority function
// (-DTF_PRIORITY_FUNCTION=name). The dispatcher evaluates it over the queued packages whenever
// it orders work, and keeps the maximum so it can pick the level that runs next.

#ifdef TF_PRIORITY_FUNCTION
__kernel void tf_priority_keys(__global const uchar *arena, __global const uint *counters,
                               __global const uint *layout, const uint procedure,
                               __global int *keys, __global volatile int *maxKey) {
    __global const uchar *in = arena + tf_region_offset(layout, procedure);
    uint count = min(counters[TF_COUNTER(procedure, TF_COUNTER_HANDED_OUT)],
               counters[TF_COUNTER(procedure, TF_COUNTER_VALID_END)]);
    uint bytes = layout[TF_LAYOUT(procedure, TF_LAYOUT_PACKAGE_BYTES)];
    for (uint i = get_global_id(0); i < count; i += get_global_size(0)) {
        int key = TF_PRIORITY_FUNCTION(in + (ulong)i * bytes);
        keys[i] = key;
        atomic_max(maxKey + procedure, key);
    }
}
#endif
