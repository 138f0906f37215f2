if(TARGET vlmhrl_base)
  vlmhrl_module_tests(MODULE base DEPS vlmhrl_base PNG::PNG ZLIB::ZLIB OpenCV::core
                      OpenCV::imgcodecs)
endif()
