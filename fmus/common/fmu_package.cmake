# Zips an FMU's staged tree (add_fmu in fmus/CMakeLists.txt), with resources/ only when the describe
# program wrote resources for it: which models have them is known from their C tables alone.
#     cmake -DSTAGE=<stage dir> -DRESOURCES=<describe's resources dir> -DFMU=<.fmu> -P fmu_package.cmake
file(GLOB resources "${RESOURCES}/*")
if(resources)
    file(COPY ${resources} DESTINATION ${STAGE}/resources)
endif()
set(entries "")
foreach(entry modelDescription.xml binaries sources documentation resources)
    if(EXISTS ${STAGE}/${entry})
        list(APPEND entries ${entry})
    endif()
endforeach()
execute_process(COMMAND ${CMAKE_COMMAND} -E tar cf ${FMU} --format=zip ${entries}
                WORKING_DIRECTORY ${STAGE} RESULT_VARIABLE result)
if(NOT result EQUAL 0)
    message(FATAL_ERROR "zipping ${FMU} failed (${result})")
endif()
