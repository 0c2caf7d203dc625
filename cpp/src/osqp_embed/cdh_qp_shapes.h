/* The embedded OSQP workspaces of the native safety projection (generated at build time by
 * cmake/osqp_projection_codegen.py from the installed osqp package; see
 * cpp/src/safety_projection.cpp). C header: included by the generated C files too. */
#ifndef CDH_QP_SHAPES_H
#define CDH_QP_SHAPES_H

#include <stddef.h>

#include "osqp_api_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/* One static object of a generated workspace: its address, size, and whether it is a
 * struct (whose pointer fields may point into other objects of the same workspace). */
typedef struct {
  void* addr;
  size_t size;
  int is_struct;
} cdh_qp_object;

/* One generated workspace: the projection QP for `rows` constraint rows. */
typedef struct {
  int rows;
  OSQPSolver* solver;
  const cdh_qp_object* objects;
  int n_objects;
} cdh_qp_shape;

extern const cdh_qp_shape* const cdh_qp_shapes[];
extern const int cdh_qp_n_shapes;
extern const char* const cdh_qp_osqp_version;

#ifdef __cplusplus
}
#endif

#endif /* CDH_QP_SHAPES_H */
