/*
 * Fuzz harness: the ASCII PLY reader, ms_mesh_read_ply().
 *
 * Input: the bytes of a PLY file, as is.  Checked on every input:
 *  - failure: a negative status with err.code equal to it and a non-empty
 *    message, and the mesh left empty ({0}) as meshio.h promises;
 *  - success: ms_mesh_validate() runs (any result), and the mesh survives
 *    an OFF and a PLY write/read round trip bit for bit.
 */

#include "fuzz.h"
#include "meshio.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_scratch(0, data, size);
    ms_mesh m = {7, 7, NULL, NULL}; /* must come back overwritten */
    ms_err err = {0};
    int rc = ms_mesh_read_ply(path, &m, &err);
    if (rc < 0) {
        fuzz_check_error("ms_mesh_read_ply", rc, &err);
        if (m.nv != 0 || m.nf != 0 || m.x || m.f)
            fuzz_fail("ms_mesh_read_ply failed (%s) but left a non-empty mesh", err.msg);
        return 0;
    }
    fuzz_mesh_roundtrip(&m);
    ms_mesh_free(&m);
    return 0;
}
