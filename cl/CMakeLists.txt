# Every kernel file, embedded as a header (see cmake/EmbedKernels.cmake).
# dispatcher_*.cl belong to the runtime; the rest to the algorithms in host/.
tierflow_embed_kernels(tierflow_dispatcher_kernels
  dispatcher_queue.cl
  dispatcher_order.cl
  dispatcher_priority.cl)
tierflow_embed_kernels(tierflow_host_kernels
  common.cl
  raycast.cl
  illumination.cl
  dykstra_project.cl
  dykstra_sparse.cl
  mumford_shah.cl
  pbvr.cl
  pbvr_superimpose.cl)
