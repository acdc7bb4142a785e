/* The SUNDIALS 7 types and functions the Model Exchange partition (me_kernel.c) uses, in place of SUNDIALS' headers. */
#ifndef COSIM_ME_SUNDIALS_H
#define COSIM_ME_SUNDIALS_H
#include <stdint.h>

/* SUNDIALS 7: sunrealtype double, sunindextype int64, SUNComm int. The functions are those of the libraries fmpy
   ships and loads (fmpy.sundials), passed by address. */
typedef void *N_Vector;
typedef int (*rhs_fn)(double t, N_Vector y, N_Vector ydot, void *data);
typedef int (*root_fn)(double t, N_Vector y, double *gout, void *data);
typedef void (*err_fn)(int line, const char *func, const char *file, const char *msg, int code, void *data,
                       void *context);
enum { CV_BDF = 2, CV_NORMAL = 1, CV_TSTOP_RETURN = 1, CV_ROOT_RETURN = 2 };

typedef struct {   /* addresses of fmpy's loaded SUNDIALS functions (cosim/me_kernel.py SUNDIALS_FUNCTIONS) */
    int (*context_create)(int comm, void **context);
    int (*context_free)(void **context);
    int (*clear_err_handlers)(void *context);
    int (*push_err_handler)(void *context, err_fn handler, void *data);
    N_Vector (*vector_new)(int64_t length, void *context);
    double *(*vector_data)(N_Vector v);
    void (*vector_destroy)(N_Vector v);
    void *(*dense_matrix)(int64_t rows, int64_t columns, void *context);
    void (*matrix_destroy)(void *matrix);
    void *(*dense_solver)(N_Vector y, void *matrix, void *context);
    int (*solver_free)(void *solver);
    void *(*create)(int lmm, void *context);
    int (*init)(void *mem, rhs_fn f, double t0, N_Vector y0);
    int (*sv_tolerances)(void *mem, double rtol, N_Vector atol);
    int (*root_init)(void *mem, int count, root_fn g);
    int (*set_linear_solver)(void *mem, void *solver, void *matrix);
    int (*set_max_step)(void *mem, double h);
    int (*set_max_num_steps)(void *mem, long count);
    int (*set_no_inactive_root_warn)(void *mem);
    int (*set_user_data)(void *mem, void *data);
    int (*set_stop_time)(void *mem, double t);
    int (*cvode)(void *mem, double tout, N_Vector yout, double *tret, int task);
    int (*reinit)(void *mem, double t0, N_Vector y0);
    void (*free)(void **mem);
    int (*num_rhs_evals)(void *mem, long *count);
    int (*num_steps)(void *mem, long *count);
} Sundials;

#endif
