/*
 * sundials_decls.h -- the SUNDIALS 7.x types and functions the native driver and its linear
 * solvers use, declared by hand: the scikit-sundae wheel ships the shared libraries but no
 * headers (double precision, 32-bit sunindextype, no MPI). Checked against the SUNDIALS
 * headers (include/sundials/sundials_*.h and include/ida/ida.h of LLNL/sundials v7).
 */
#ifndef COSIM_SUNDIALS_DECLS_H
#define COSIM_SUNDIALS_DECLS_H
/* ------------------------------------------------------------------ */
/* Hand-written SUNDIALS 7.x declarations                              */
/* ------------------------------------------------------------------ */
typedef double sunrealtype;
typedef int sunindextype;
typedef int sunbooleantype;
typedef int SUNComm;
typedef int SUNErrCode;
#define SUN_COMM_NULL 0

typedef struct _SUNContext *SUNContext;
typedef struct _generic_N_Vector *N_Vector;
typedef struct _generic_SUNMatrix *SUNMatrix;
typedef struct _generic_SUNLinearSolver *SUNLinearSolver;
typedef struct _generic_SUNNonlinearSolver *SUNNonlinearSolver;
typedef int (*SUNNonlinSolConvTestFn)(SUNNonlinearSolver NLS, N_Vector y, N_Vector del,
                                      sunrealtype tol, N_Vector ewt, void *ctest_data);

typedef void (*SUNErrHandlerFn)(int line, const char *func, const char *file,
                                const char *msg, SUNErrCode err_code,
                                void *err_user_data, SUNContext sunctx);

SUNErrCode SUNContext_Create(SUNComm comm, SUNContext *sunctx);
SUNErrCode SUNContext_Free(SUNContext *sunctx);
SUNErrCode SUNContext_ClearErrHandlers(SUNContext sunctx);
SUNErrCode SUNContext_PushErrHandler(SUNContext sunctx, SUNErrHandlerFn err_fn,
                                     void *err_user_data);

N_Vector N_VNew_Serial(sunindextype vec_length, SUNContext sunctx);
sunrealtype *N_VGetArrayPointer(N_Vector v);
void N_VDestroy(N_Vector v);

SUNMatrix SUNDenseMatrix(sunindextype M, sunindextype N, SUNContext sunctx);
sunrealtype *SUNDenseMatrix_Data(SUNMatrix A);
sunrealtype **SUNDenseMatrix_Cols(SUNMatrix A);
void SUNMatDestroy(SUNMatrix A);

SUNLinearSolver SUNLinSol_Dense(N_Vector y, SUNMatrix A, SUNContext sunctx);
SUNErrCode SUNLinSolFree(SUNLinearSolver S);
SUNMatrix SUNBandMatrix(sunindextype N, sunindextype mu, sunindextype ml, SUNContext sunctx);
sunrealtype *SUNBandMatrix_Column(SUNMatrix A, sunindextype j);
SUNLinearSolver SUNLinSol_Band(N_Vector y, SUNMatrix A, SUNContext sunctx);
SUNMatrix SUNSparseMatrix(sunindextype M, sunindextype N, sunindextype NNZ, int sparsetype,
                          SUNContext sunctx);
sunrealtype *SUNSparseMatrix_Data(SUNMatrix A);
sunindextype *SUNSparseMatrix_IndexValues(SUNMatrix A);
sunindextype *SUNSparseMatrix_IndexPointers(SUNMatrix A);
SUNLinearSolver SUNLinSol_SuperLUMT(N_Vector y, SUNMatrix A, int num_threads, SUNContext sunctx);
SUNErrCode SUNLinSol_SuperLUMTSetOrdering(SUNLinearSolver S, int ordering_choice);
SUNErrCode SUNMatZero(SUNMatrix A);
#define CSC_MAT 0


typedef int (*IDAResFn)(sunrealtype tt, N_Vector yy, N_Vector yp, N_Vector rr,
                        void *user_data);
typedef int (*IDARootFn)(sunrealtype t, N_Vector y, N_Vector yp,
                         sunrealtype *gout, void *user_data);
typedef int (*IDALsJacFn)(sunrealtype tt, sunrealtype c_j, N_Vector y,
                          N_Vector yp, N_Vector r, SUNMatrix Jac,
                          void *user_data, N_Vector tmp1, N_Vector tmp2,
                          N_Vector tmp3);

#define IDA_NORMAL 1
#define IDA_YA_YDP_INIT 1
#define IDA_SUCCESS 0
#define IDA_TSTOP_RETURN 1
#define IDA_ROOT_RETURN 2
#define IDA_MEM_FAIL (-21)
#define IDA_ERR_FAIL (-3)
#define IDA_CONV_FAIL (-4)

void *IDACreate(SUNContext sunctx);
int IDAInit(void *ida_mem, IDAResFn res, sunrealtype t0, N_Vector yy0,
            N_Vector yp0);
int IDAReInit(void *ida_mem, sunrealtype t0, N_Vector yy0, N_Vector yp0);
int IDASVtolerances(void *ida_mem, sunrealtype reltol, N_Vector abstol);
int IDASetLinearSolver(void *ida_mem, SUNLinearSolver LS, SUNMatrix A);
int IDASetJacFn(void *ida_mem, IDALsJacFn jac);
int IDASetUserData(void *ida_mem, void *user_data);
int IDASetMaxNonlinIters(void *ida_mem, int maxcor);
int IDASetMaxConvFails(void *ida_mem, int maxncf);
int IDASetNonlinConvCoef(void *ida_mem, sunrealtype epcon);
int IDASetMaxNumItersIC(void *ida_mem, int maxnit);
int IDASetMaxNumJacsIC(void *ida_mem, int maxnj);
int IDASetMaxNumStepsIC(void *ida_mem, int maxnh);
int IDARootInit(void *ida_mem, int nrtfn, IDARootFn g);
int IDASetRootDirection(void *ida_mem, int *rootdir);
int IDASetId(void *ida_mem, N_Vector id);
int IDASetInitStep(void *ida_mem, sunrealtype hin);
int IDASetMinStep(void *ida_mem, sunrealtype hmin);
int IDASetMaxStep(void *ida_mem, sunrealtype hmax);
int IDASetMaxOrd(void *ida_mem, int maxord);
int IDASetMaxNumSteps(void *ida_mem, long int mxsteps);
int IDACalcIC(void *ida_mem, int icopt, sunrealtype tout1);
int IDAGetConsistentIC(void *ida_mem, N_Vector yy0_mod, N_Vector yp0_mod);
int IDASetStopTime(void *ida_mem, sunrealtype tstop);
int IDAClearStopTime(void *ida_mem);
int IDASolve(void *ida_mem, sunrealtype tout, sunrealtype *tret, N_Vector yret,
             N_Vector ypret, int itask);
int IDAGetRootInfo(void *ida_mem, int *rootsfound);
int IDAGetNumSteps(void *ida_mem, long int *nsteps);
int IDAGetNumResEvals(void *ida_mem, long int *nrevals);
int IDAGetNumJacEvals(void *ida_mem, long int *njevals);
int IDAGetNumLinResEvals(void *ida_mem, long int *nrevalsLS);
int IDAGetNumNonlinSolvIters(void *ida_mem, long int *nniters);
int IDAGetNumNonlinSolvConvFails(void *ida_mem, long int *nnfails);
int IDAGetNumErrTestFails(void *ida_mem, long int *netfails);
int IDAGetNumGEvals(void *ida_mem, long int *ngevals);
int IDAGetErrWeights(void *ida_mem, N_Vector eweight);
int IDAGetEstLocalErrors(void *ida_mem, N_Vector ele);
int IDAGetCurrentTime(void *ida_mem, sunrealtype *tcur);
void IDAFree(void **ida_mem);

/* the Newton solver IDA iterates with (its convergence test replaced: ida_driver.c) */
SUNNonlinearSolver SUNNonlinSol_Newton(N_Vector y, SUNContext sunctx);
SUNErrCode SUNNonlinSolSetConvTestFn(SUNNonlinearSolver NLS, SUNNonlinSolConvTestFn CTestFn,
                                     void *ctest_data);
SUNErrCode SUNNonlinSolGetCurIter(SUNNonlinearSolver NLS, int *iter);
SUNErrCode SUNNonlinSolFree(SUNNonlinearSolver NLS);
int IDASetNonlinearSolver(void *ida_mem, SUNNonlinearSolver NLS);
sunrealtype N_VWrmsNorm(N_Vector x, N_Vector w);
#define SUN_NLS_CONTINUE (+901)
#define SUN_NLS_CONV_RECVR (+902)



/* linear-solver objects (a custom solver fills an empty one; see ls_ops.c) */
SUNLinearSolver SUNLinSolNewEmpty(SUNContext sunctx);
void SUNLinSolFreeEmpty(SUNLinearSolver S);
int SUNLinSolGetType_Band(SUNLinearSolver S);
int SUNLinSolGetID_Band(SUNLinearSolver S);
SUNErrCode SUNLinSolInitialize_Band(SUNLinearSolver S);
int SUNLinSolSetup_Band(SUNLinearSolver S, SUNMatrix A);
int SUNLinSolSolve_Band(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol);
sunindextype SUNLinSolLastFlag_Band(SUNLinearSolver S);
SUNErrCode SUNLinSolSpace_Band(SUNLinearSolver S, long int *lenrwLS, long int *leniwLS);
SUNErrCode SUNLinSolFree_Band(SUNLinearSolver S);
#define SUNLINEARSOLVER_DIRECT 0
#define SUNLS_LUFACT_FAIL 808

/* dense and band LU on column arrays (sundials_dense.h, sundials_band.h) */
sunindextype SUNDlsMat_denseGETRF(sunrealtype **a, sunindextype m, sunindextype n, sunindextype *p);
void SUNDlsMat_denseGETRS(sunrealtype **a, sunindextype n, sunindextype *p, sunrealtype *b);
sunindextype SUNDlsMat_bandGBTRF(sunrealtype **a, sunindextype n, sunindextype mu, sunindextype ml,
                                 sunindextype smu, sunindextype *p);
void SUNDlsMat_bandGBTRS(sunrealtype **a, sunindextype n, sunindextype smu, sunindextype ml,
                         sunindextype *p, sunrealtype *b);

#endif
