# Layers, bottom to top (docs/architecture.md). A layer uses only those above it in this list.
foreach(module core lie camera mesh metrology render microscope features calib track live sfm dense serve eval apps)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()

# Umbrella target semvis::semvis over every module library.
get_property(semvis_modules GLOBAL PROPERTY SEMVIS_MODULES)
add_library(semvis_semvis INTERFACE)
add_library(semvis::semvis ALIAS semvis_semvis)
set_target_properties(semvis_semvis PROPERTIES EXPORT_NAME semvis)
target_link_libraries(semvis_semvis INTERFACE ${semvis_modules})
list(TRANSFORM semvis_modules REPLACE "^semvis_" "semvis::" OUTPUT_VARIABLE semvis_module_aliases)
semvis_install_component(semvis semvis_semvis ${semvis_module_aliases})
