# Writes the GUI point-cloud test's datasets (cmake -DPLENO=... -DDIR=... -P points_dataset.cmake):
# DIR/scene, a small render of the built-in scene as an instant-ngp transforms.json whose
# ply_file_path names points.ply (an ASCII grid of 31^3 green points in the box [-1.5, 1.5]^3, dense enough
# that toggling them changes the frame far more than frame-to-frame noise), and
# DIR/scene/transforms_badply.json, the same cameras naming a corrupt PLY.
file(REMOVE_RECURSE ${DIR})
execute_process(COMMAND ${PLENO} make-scene ${DIR}/scene --views 4 --test-views 0 --size 48
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "pleno make-scene failed: ${rc}")
endif()
file(READ ${DIR}/scene/transforms_train.json doc)
file(REMOVE ${DIR}/scene/transforms_train.json ${DIR}/scene/transforms_test.json ${DIR}/scene/transforms_val.json)
string(JSON good SET "${doc}" ply_file_path "\"points.ply\"")
file(WRITE ${DIR}/scene/transforms.json "${good}")
string(JSON bad SET "${doc}" ply_file_path "\"badply.ply\"")
file(WRITE ${DIR}/scene/transforms_badply.json "${bad}")
file(WRITE ${DIR}/scene/badply.ply "ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n"
                                   "property float y\nproperty float z\nend_header\nab")
set(ply "ply\nformat ascii 1.0\nelement vertex 29791\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
foreach(i RANGE 0 30)
  foreach(j RANGE 0 30)
    foreach(k RANGE 0 30)
      math(EXPR x "${i} * 10 - 150")
      math(EXPR y "${j} * 10 - 150")
      math(EXPR z "${k} * 10 - 150")
      string(APPEND ply "${x}e-2 ${y}e-2 ${z}e-2 0 255 0\n")
    endforeach()
  endforeach()
endforeach()
file(WRITE ${DIR}/scene/points.ply "${ply}")
