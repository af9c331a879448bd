# Writes the GUI import test's photos (cmake -DPLENO=... -DDIR=... -P import_dataset.cmake): 36
# turntable photos of the built-in scene inside a close textured surround (pleno make-scene
# --photos), in DIR/cap/images. DIR is emptied first, so no dataset from an earlier run is there
# for the import to resume from (it would skip the mapping the test watches).
file(REMOVE_RECURSE ${DIR})
execute_process(COMMAND ${PLENO} make-scene ${DIR}/cap --photos --surround 5.5 --views 1 --test-views 35 --size 320
                        --supersample 2
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "pleno make-scene failed: ${rc}")
endif()
