# Finds the four OpenCV modules we use from Debian's per-module -dev packages (the umbrella
# libopencv-dev, which carries OpenCVConfig.cmake, pulls in ~95 packages we do not need).
# Defines imported targets OpenCV::core, OpenCV::imgproc, OpenCV::imgcodecs, OpenCV::videoio.
find_path(OpenCVModules_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4)
set(_ocv_vars OpenCVModules_INCLUDE_DIR)
foreach(_m core imgproc imgcodecs videoio)
  find_library(OpenCVModules_${_m}_LIBRARY opencv_${_m})
  list(APPEND _ocv_vars OpenCVModules_${_m}_LIBRARY)
endforeach()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(OpenCVModules REQUIRED_VARS ${_ocv_vars})
if(OpenCVModules_FOUND)
  foreach(_m core imgproc imgcodecs videoio)
    if(NOT TARGET OpenCV::${_m})
      add_library(OpenCV::${_m} UNKNOWN IMPORTED)
      set_target_properties(OpenCV::${_m} PROPERTIES
        IMPORTED_LOCATION ${OpenCVModules_${_m}_LIBRARY}
        INTERFACE_INCLUDE_DIRECTORIES ${OpenCVModules_INCLUDE_DIR})
    endif()
  endforeach()
endif()
