#pragma once
// tierflow's dispatcher: read this first. It includes everything a program that runs work on
// the dispatcher needs; the details are in the headers named below.
//
// Vocabulary
//   procedure     an OpenCL kernel that starts with TF_PROCEDURE_PARAMS and consumes work
//                 packages of one type; it may emit packages for any procedure of its graph
//                 (tf_reserve + tf_slot, cl/dispatcher_queue.cl). graph.h: Procedure.
//   work package  a fixed-size plain record (a multiple of 4 bytes) in a device-resident queue;
//                 the host sees it only when it uploads the initial ones.
//   graph         procedures as nodes; an edge a.precede(b) lets b start only once a and all
//                 it emitted drained. graph.h: Graph, Task.
//   event         a graph started with initial packages, a priority, an optional deadline or
//                 cancel token, and hints for tier one (cost, residency, splittable).
//                 event.h: Event, CancelToken.
//   executor      runs events over the selected devices, generation after generation (launch
//                 what has work, swap the queue arenas, read back the counters) until the graph
//                 drains. executor.h: Executor, ExecutorOptions; device.h: discoverDevices,
//                 selectDevices.
//   tier one      across devices: places events, and splits a splittable event's packages, by
//                 each device's measured rate and fixed cost per graph (load_balance.h).
//   tier two      within a device, between generations: static priorities or a priority
//                 function of the record; only the highest queued level runs, the rest waits.
//   tier three    within a launch: how a procedure's packages map to work-items, one work-item
//                 or one work-group per package, striding over the queue (graph.h:
//                 PackageMapping); queues grow on overflow and deferred packages run again.
//   binder        a procedure's function that sets its own kernel arguments (those after
//                 TF_PROCEDURE_PARAMS) once per event and device, on that device's thread,
//                 several devices at once. graph.h: ArgumentBinder.
//   per-device data  one value or Buffer per device, made by the binder on first use and kept
//                 across events; read back, concatenated or reduced over the devices that ran
//                 an event. per_device.h: PerDevice, readEach, concatenate, reduce.
//   deadline, cancel  stop an event between generations (Event::deadline, Event::timeout,
//                 CancelToken); what was still queued is reported as dropped.
//   run report    what a run did: outcome, generations, packages, launches, deferrals, drops,
//                 kernel, set-up and wall time per procedure and device, where the packages
//                 ran; toJson(). run_report.h: RunReport (append and combineConcurrent merge
//                 parts run one after another or at the same time).
//
// Headers: device.h, device_context.h (buffers, kernel arguments, the program cache),
// cl_handle.h and cl_error.h (RAII OpenCL objects, ClError), graph.h, event.h, executor.h,
// per_device.h, run_report.h. For kernels: dispatcher/dispatcher_queue.cl in the installed
// include tree (tf_reserve, tf_slot, tf_defer, TF_FOR_EACH_PACKAGE, ...), which the dispatcher
// prepends to every procedure's source. tuning_table.h (per-device tuning values) is not
// included: few programs need it. dispatcher/detail/ is the engine itself and no part of the API.
//
// Example: tests/install/example.cpp, also the README's "Writing a procedure": two procedures
// (a countdown tree and a tally of its leaves), a splittable event over every device, the
// per-device results reduced to one exact total.

#include "dispatcher/cl_error.h"
#include "dispatcher/cl_handle.h"
#include "dispatcher/device.h"
#include "dispatcher/device_context.h"
#include "dispatcher/event.h"
#include "dispatcher/executor.h"
#include "dispatcher/graph.h"
#include "dispatcher/per_device.h"
#include "dispatcher/run_report.h"
