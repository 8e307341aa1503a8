# Embeds OpenCL C sources into the binary (the CLBlast pattern): every `cl/NAME.cl`
# becomes a generated header `tierflow/cl/NAME.cl.h` holding
#   namespace tierflow::cl_source { inline constexpr std::string_view NAME = R"...(...)..."; }
# so that no binary ever searches the disk for kernels.
function(tierflow_embed_kernels target)
  set(out_dir ${CMAKE_BINARY_DIR}/generated/tierflow/cl)
  foreach(cl_file IN LISTS ARGN)
    get_filename_component(name ${cl_file} NAME_WE)
    get_filename_component(abs ${cl_file} ABSOLUTE)
    set(header ${out_dir}/${name}.cl.h)
    add_custom_command(OUTPUT ${header}
      COMMAND ${CMAKE_COMMAND} -DINPUT=${abs} -DOUTPUT=${header} -DNAME=${name}
              -P ${PROJECT_SOURCE_DIR}/cmake/EmbedOneKernel.cmake
      DEPENDS ${abs} ${PROJECT_SOURCE_DIR}/cmake/EmbedOneKernel.cmake
      COMMENT "Embedding OpenCL source ${name}.cl" VERBATIM)
    list(APPEND headers ${header})
  endforeach()
  add_custom_target(${target} DEPENDS ${headers})
endfunction()
