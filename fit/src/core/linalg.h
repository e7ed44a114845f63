/* Small dense linear algebra of libbtf_fit. Not installed. */
#ifndef BTF_CORE_LINALG_H
#define BTF_CORE_LINALG_H

/* In-place Cholesky solve of the symmetric positive definite n x n system
 * a x = b (row-major a, b overwritten by x). Returns 0 on success, -1 when a
 * is not numerically positive definite or the result is not finite. */
int btf__chol_solve(double *a, double *b, int n);

#endif
