/* The dispatcher's queue words, shared by the host (included as a header) and the device
   (embedded and prepended to cl/dispatcher_queue.cl and cl/dispatcher_order.cl). Plain
   defines only: this file is C++ and OpenCL C at once. Change the queue layout here and
   both sides follow.

   Counter block: TF_COUNTER_WORDS uints per procedure and counter set (the sets rotate over
   the arenas, see dispatcher/detail/generation_engine.cpp). One small read of the output
   blocks tells the dispatcher everything about a generation.
     [TF_COUNTER_HANDED_OUT] slots handed out by reservations (may pass the capacity)
     [TF_COUNTER_VALID_END]  end of the dense valid prefix: starts at the capacity, lowered
                             to the smallest failing reservation's start
     [TF_COUNTER_DEMAND]     packages asked for by reservations that did not fit
     [TF_COUNTER_DEFERRED]   packages of this procedure that deferred themselves in the
                             generation writing this counter set
     [TF_COUNTER_FAILED]     packages of this procedure whose reservation failed in that
                             generation; more failures than deferrals means lost work
     [TF_COUNTER_HOLES]      slots of this queue that a multi-queue reservation won but may not
                             fill, because another of its queues was full (tf_reserve_many)
   The packages a queue holds are min(handed out, valid end), holes included.

   Behind the procedures' blocks: one word of set flags (TF_SET_FLAGS), then one hole bitmap
   per procedure (a bit per slot, at the word the layout block names). TF_SET_HAS_HOLES says
   that the generation writing the set left holes; a generation whose input set has holes (or
   is frozen) runs nothing and marks its output TF_SET_FROZEN, so the generations enqueued
   behind it are no-ops until the dispatcher has compacted the holes away.

   Layout block: TF_LAYOUT_WORDS uints per procedure, the same for every arena.
     [TF_LAYOUT_OFFSET_LO], [TF_LAYOUT_OFFSET_HI]  byte offset of its region (64 bits)
     [TF_LAYOUT_CAPACITY]                          packages the region holds
     [TF_LAYOUT_PACKAGE_BYTES]                     bytes per package record
     [TF_LAYOUT_HOLE_WORD]                         first word of its hole bitmap in a counter set */
#ifndef TF_QUEUE_LAYOUT_H
#define TF_QUEUE_LAYOUT_H

#define TF_COUNTER_WORDS 6
#define TF_COUNTER_HANDED_OUT 0
#define TF_COUNTER_VALID_END 1
#define TF_COUNTER_DEMAND 2
#define TF_COUNTER_DEFERRED 3
#define TF_COUNTER_FAILED 4
#define TF_COUNTER_HOLES 5
/* Index of `word` of procedure `p`'s counter block. */
#define TF_COUNTER(p, word) (TF_COUNTER_WORDS * (p) + (word))
/* Empties procedure `p`'s block of counter set `set`: nothing handed out, the valid prefix the
   whole `capacity` (the one reset every kernel that empties a set uses). */
#define TF_CLEAR_COUNTERS(set, p, capacity)                  \
    do {                                                     \
        (set)[TF_COUNTER(p, TF_COUNTER_HANDED_OUT)] = 0;     \
        (set)[TF_COUNTER(p, TF_COUNTER_VALID_END)] = (capacity); \
        (set)[TF_COUNTER(p, TF_COUNTER_DEMAND)] = 0;         \
        (set)[TF_COUNTER(p, TF_COUNTER_DEFERRED)] = 0;       \
        (set)[TF_COUNTER(p, TF_COUNTER_FAILED)] = 0;         \
        (set)[TF_COUNTER(p, TF_COUNTER_HOLES)] = 0;          \
    } while (0)
/* The set's flags word behind the blocks of `procedures` procedures, and the words before the
   hole bitmaps (what one readback of a set needs). */
#define TF_SET_FLAGS(procedures) (TF_COUNTER_WORDS * (procedures))
#define TF_COUNTER_HEADER_WORDS(procedures) (TF_COUNTER_WORDS * (procedures) + 1)
#define TF_SET_HAS_HOLES 1u
#define TF_SET_FROZEN 2u

#define TF_LAYOUT_WORDS 5
#define TF_LAYOUT_OFFSET_LO 0
#define TF_LAYOUT_OFFSET_HI 1
#define TF_LAYOUT_CAPACITY 2
#define TF_LAYOUT_PACKAGE_BYTES 3
#define TF_LAYOUT_HOLE_WORD 4
/* Index of `word` of procedure `p`'s layout block. */
#define TF_LAYOUT(p, word) (TF_LAYOUT_WORDS * (p) + (word))

/* The resident executor's control block (cl/dispatcher_resident.cl): uints the host writes
   before a launch and reads after it. */
#define TF_RESIDENT_START 0        // 0 waiting, 1 all groups arrived, 2 aborted
#define TF_RESIDENT_ARRIVALS 1
#define TF_RESIDENT_BARRIER_COUNT 2
#define TF_RESIDENT_BARRIER_EPOCH 3
#define TF_RESIDENT_IN_ARENA 4     // 0 or 1: the arena the next generation reads
#define TF_RESIDENT_IN_SET 5       // counter sets: read, written, and the third
#define TF_RESIDENT_OUT_SET 6
#define TF_RESIDENT_SPARE_SET 7
#define TF_RESIDENT_GENERATIONS 8  // generations run by this launch
#define TF_RESIDENT_WORKING 9      // of which with packages to run
#define TF_RESIDENT_EXIT 10        // why the loop ended (TF_EXIT_*), TF_EXIT_RUNNING while it runs
#define TF_RESIDENT_ANY_CARRY 11
#define TF_RESIDENT_HEADER 16
// Per procedure p: its action this generation, and what it ran in this launch.
#define TF_RESIDENT_ACTION(p) (TF_RESIDENT_HEADER + (p))
#define TF_RESIDENT_PACKAGES(p, procedures) (TF_RESIDENT_HEADER + (procedures) + (p))
#define TF_RESIDENT_LAUNCHES(p, procedures) (TF_RESIDENT_HEADER + 2 * (procedures) + (p))
#define TF_RESIDENT_WORDS(procedures) (TF_RESIDENT_HEADER + 3 * (procedures))

#define TF_EXIT_RUNNING 0u
#define TF_EXIT_DRAINED 1u
#define TF_EXIT_BUDGET 2u    // the launch ran its generations; more are queued
#define TF_EXIT_HOST 3u      // deferrals, holes or lost work: the host must merge or stop
#define TF_EXIT_ABORTED 4u   // not every group ran at once: nothing was done

#define TF_ACTION_IDLE 0u
#define TF_ACTION_RUN 1u
#define TF_ACTION_CARRY 2u

// Plan words (host-written, per procedure): ancestors as a bit mask, the static priority.
#define TF_PLAN_ANCESTORS(p) (2 * (p))
#define TF_PLAN_PRIORITY(p) (2 * (p) + 1)

#endif
