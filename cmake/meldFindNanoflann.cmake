# nanoflann is header-only. Debian 12 ships 1.4.x without a CMake package, so look for the header
# first through a config package (newer nanoflann), then by path. Defines the target meld::nanoflann.
if(NOT TARGET meld::nanoflann)
  find_package(nanoflann CONFIG QUIET)
  if(TARGET nanoflann::nanoflann)
    add_library(meld::nanoflann INTERFACE IMPORTED)
    set_target_properties(meld::nanoflann PROPERTIES INTERFACE_LINK_LIBRARIES nanoflann::nanoflann)
  else()
    find_path(MELD_NANOFLANN_INCLUDE_DIR nanoflann.hpp
              DOC "Directory that holds nanoflann.hpp")
    if(NOT MELD_NANOFLANN_INCLUDE_DIR)
      message(FATAL_ERROR "meld needs nanoflann (header nanoflann.hpp): install libnanoflann-dev "
                          "or set MELD_NANOFLANN_INCLUDE_DIR")
    endif()
    add_library(meld::nanoflann INTERFACE IMPORTED)
    set_target_properties(meld::nanoflann PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${MELD_NANOFLANN_INCLUDE_DIR}")
  endif()
endif()
