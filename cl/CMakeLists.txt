# Every kernel file, embedded as a header (see cmake/EmbedKernels.cmake).
# dispatcher_*.cl belong to the runtime; the rest to the algorithms in host/.
# dispatcher/queue_layout.h is C++ and OpenCL C at once: the host includes it, and the
# engine prepends its embedded copy to dispatcher_queue.cl and dispatcher_order.cl.
tierflow_embed_kernels(tierflow_dispatcher_kernels
  ${PROJECT_SOURCE_DIR}/dispatcher/queue_layout.h
  dispatcher_queue.cl
  dispatcher_order.cl
  dispatcher_priority.cl
  dispatcher_resident.cl)
tierflow_embed_kernels(tierflow_host_kernels
  common.cl
  philox.cl
  raycast.cl
  illumination.cl
  dykstra_project.cl
  dykstra_sparse.cl
  mumford_shah.cl
  pbvr.cl
  pbvr_counts.cl
  pbvr_superimpose.cl
  image_encode.cl)
