# `semvis serve`: the live viewer's HTTP server (issue 18) over the live loop and the replay.
# cpp-httplib is Debian's split build (libcpp-httplib-dev: httplib.h + libcpp-httplib.so, built
# with OpenSSL, zlib and Brotli); its definitions must match the library's, and it stays out of
# the public headers.
set(SEMVIS_HTTPLIB_DEFINITIONS CPPHTTPLIB_OPENSSL_SUPPORT CPPHTTPLIB_ZLIB_SUPPORT CPPHTTPLIB_BROTLI_SUPPORT)
find_library(SEMVIS_HTTPLIB_LIBRARY NAMES cpp-httplib)
find_path(SEMVIS_HTTPLIB_INCLUDE_DIR httplib.h)
if(NOT SEMVIS_HTTPLIB_LIBRARY OR NOT SEMVIS_HTTPLIB_INCLUDE_DIR)
  message(FATAL_ERROR "semvis serve needs cpp-httplib (Debian: libcpp-httplib-dev; scripts/setup.sh installs it)")
endif()
find_package(Threads REQUIRED)

semvis_add_library(NAME serve
  SRCS path_safety.cc token.cc recon_browser.cc serve_session.cc server.cc
  DEPS semvis::live semvis::sfm semvis::track semvis::microscope semvis::image_io semvis::core
  PRIVATE_DEPS nlohmann_json::nlohmann_json cpp-httplib Threads::Threads ${OpenCV_LIBS})
target_compile_definitions(semvis_serve PRIVATE ${SEMVIS_HTTPLIB_DEFINITIONS})
target_include_directories(semvis_serve SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Where the page is found when --web-root is not given (server.h: DefaultWebRoot).
target_compile_definitions(semvis_serve PRIVATE SEMVIS_SOURCE_WEB_DIR="${PROJECT_SOURCE_DIR}/web"
                                                SEMVIS_INSTALL_WEB_DIR="${CMAKE_INSTALL_PREFIX}/share/semvis/web")
if(EXISTS ${PROJECT_SOURCE_DIR}/web)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/web/ DESTINATION share/semvis/web)
endif()

semvis_add_test(MODULE serve NAME path_safety SRCS path_safety_test.cc DEPS semvis::serve)
semvis_add_test(MODULE serve NAME token SRCS token_test.cc DEPS semvis::serve)
semvis_add_test(MODULE serve NAME recon_browser SRCS recon_browser_test.cc DEPS semvis::serve nlohmann_json::nlohmann_json)
semvis_add_test(MODULE serve NAME serve_session SRCS serve_session_test.cc
  DEPS semvis::serve nlohmann_json::nlohmann_json)
semvis_add_test(MODULE serve NAME server SRCS server_test.cc
  DEPS semvis::serve nlohmann_json::nlohmann_json cpp-httplib Threads::Threads)
if(TARGET test_serve_server)
  target_compile_definitions(test_serve_server PRIVATE ${SEMVIS_HTTPLIB_DEFINITIONS})
endif()
# The session against `semvis live` itself (the executable is defined later, in apps/).
if(TARGET test_serve_serve_session)
  target_compile_definitions(test_serve_serve_session PRIVATE SEMVIS_EXE="$<TARGET_FILE:semvis>")
  add_dependencies(test_serve_serve_session semvis)
endif()

# The server side of the viewer's latency (bench/viewer_latency.cc): a live session, paced in
# real time, and an SSE client that fetches each overlay. Not Google Benchmark: it measures the
# distribution over a running session.
if(SEMVIS_BUILD_BENCHMARKS)
  add_executable(bench_viewer_latency ${PROJECT_SOURCE_DIR}/bench/viewer_latency.cc)
  target_link_libraries(bench_viewer_latency PRIVATE semvis::serve nlohmann_json::nlohmann_json cpp-httplib Threads::Threads)
  target_compile_options(bench_viewer_latency PRIVATE ${SEMVIS_WARNINGS})
  target_compile_definitions(bench_viewer_latency PRIVATE ${SEMVIS_HTTPLIB_DEFINITIONS} SEMVIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
