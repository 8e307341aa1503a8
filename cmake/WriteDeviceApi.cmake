# Writes the installed device-side API: a documented preamble, then exactly the text the
# dispatcher prepends to every procedure's source (dispatcher/queue_layout.h, a newline,
# cl/dispatcher_queue.cl; see withQueueLayout in dispatcher/detail/generation_engine.cpp).
#   cmake -DQUEUE_LAYOUT=<queue_layout.h> -DQUEUE_SOURCE=<dispatcher_queue.cl> -DOUTPUT=<file> -P WriteDeviceApi.cmake
file(READ ${QUEUE_LAYOUT} layout)
file(READ ${QUEUE_SOURCE} queue)
set(preamble [[
// tierflow's device-side API for procedure kernels, as installed: TF_PROCEDURE_PARAMS,
// TF_CONTEXT, TF_FOR_EACH_PACKAGE, tf_package, tf_reserve, tf_slot, tf_defer and the rest.
//
// Do not #include this file in a kernel: the dispatcher prepends it to every procedure's source
// automatically, together with -DTF_PROC_<name>=<index> for each procedure of the graph and
// -DTF_PROCEDURE_COUNT, and a second copy would define everything twice. It is installed to be
// read, and for editors and language servers (for clangd, for example, a kernel file's
// compile flags "-xcl -include dispatcher/dispatcher_queue.cl -DTF_PROC_name=0" with this
// include directory). The rules for writing a procedure are in the README's "Writing a
// procedure". Generated from dispatcher/queue_layout.h and cl/dispatcher_queue.cl; what follows
// is the prepended text, word for word.

]])
file(WRITE ${OUTPUT}.tmp "${preamble}${layout}\n${queue}")
file(COPY_FILE ${OUTPUT}.tmp ${OUTPUT} ONLY_IF_DIFFERENT)
file(REMOVE ${OUTPUT}.tmp)
