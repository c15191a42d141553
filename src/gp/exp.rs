//! e^x for many x at once, four to an AVX2 register, giving what `f64::exp` gives in every bit
//! where the system's libm is glibc's (checked on glibc 2.36, whose exp takes its FMA path on a
//! CPU with AVX2 and FMA; on any other libm the self-check below decides) — so the kernels'
//! values, and every search that reads them, are the same whichever path computed them.
//!
//! The method is the table-driven one of glibc's exp since 2.28 (Szabolcs Nagy's, from Arm's
//! optimized-routines): with N = 128, x = k ln2/N + r, |r| ≤ ln2/2N, and
//! e^x = 2^(k/N) · e^r ≈ s + s·(t + r + r²(C₂ + r C₃) + r⁴(C₄ + r C₅)), where 2^(k/N) = s·(1 + t)
//! is read from a table of 128 pairs. The operations here are that path's own, in its order, each
//! multiply-add fused where it fuses them, so each lane rounds as it does. Inputs off that path
//! (|x| < 2⁻⁵⁴, |x| ≥ 512, NaN) are left to `f64::exp`, lane by lane, but for x ≤ −746, where
//! e^x rounds to +0 and libm returns it. Since the equality rests on the system's
//! libm, it is checked once per process on 4,096 inputs ([`agrees_with_libm`]) and the vector
//! path is used only where it holds; `tests/gp_dense.rs` holds the two to each other on many more.

use std::sync::OnceLock;

/// 128 / ln 2, and −ln 2 / 128 split into a high part (its last 13 bits zero) and the rest.
const INV_LN2_N: f64 = f64::from_bits(0x4067_1547_652b_82fe);
const NEG_LN2_HI_N: f64 = f64::from_bits(0xbf76_2e42_fefa_0000);
const NEG_LN2_LO_N: f64 = f64::from_bits(0xbd0c_f79a_bc9e_3b3a);
/// 1.5 · 2⁵²: adding it rounds z to an integer held in the low bits.
const SHIFT: f64 = f64::from_bits(0x4338_0000_0000_0000);
/// The polynomial's coefficients C₂ … C₅ (near 1/2!, 1/3!, 1/4!, 1/5!, fitted on |r| ≤ ln2/256).
const C2: f64 = f64::from_bits(0x3fdf_ffff_ffff_fdbd);
const C3: f64 = f64::from_bits(0x3fc5_5555_5555_543c);
const C4: f64 = f64::from_bits(0x3fa5_5555_cf17_2b91);
const C5: f64 = f64::from_bits(0x3f81_1111_67a4_d017);

/// For k = 0 … 127: [bits of t_k, bits of s_k − (k << 45)], where s_k is 2^(k/128) rounded to
/// the nearest double and t_k = (2^(k/128) − s_k)/s_k rounded (both computed to 80 significant
/// digits). Adding k·2⁴⁵ (the integer part of k/128 lands in the exponent) gives the scale.
#[rustfmt::skip]
const TABLE: [[u64; 2]; 128] = [
    [0x0000000000000000, 0x3ff0000000000000],
    [0x3c9b3b4f1a88bf6e, 0x3feff63da9fb3335],
    [0xbc7160139cd8dc5d, 0x3fefec9a3e778061],
    [0xbc905e7a108766d1, 0x3fefe315e86e7f85],
    [0x3c8cd2523567f613, 0x3fefd9b0d3158574],
    [0xbc8bce8023f98efa, 0x3fefd06b29ddf6de],
    [0x3c60f74e61e6c861, 0x3fefc74518759bc8],
    [0x3c90a3e45b33d399, 0x3fefbe3ecac6f383],
    [0x3c979aa65d837b6d, 0x3fefb5586cf9890f],
    [0x3c8eb51a92fdeffc, 0x3fefac922b7247f7],
    [0x3c3ebe3d702f9cd1, 0x3fefa3ec32d3d1a2],
    [0xbc6a033489906e0b, 0x3fef9b66affed31b],
    [0xbc9556522a2fbd0e, 0x3fef9301d0125b51],
    [0xbc5080ef8c4eea55, 0x3fef8abdc06c31cc],
    [0xbc91c923b9d5f416, 0x3fef829aaea92de0],
    [0x3c80d3e3e95c55af, 0x3fef7a98c8a58e51],
    [0xbc801b15eaa59348, 0x3fef72b83c7d517b],
    [0xbc8f1ff055de323d, 0x3fef6af9388c8dea],
    [0x3c8b898c3f1353bf, 0x3fef635beb6fcb75],
    [0xbc96d99c7611eb26, 0x3fef5be084045cd4],
    [0x3c9aecf73e3a2f60, 0x3fef54873168b9aa],
    [0xbc8fe782cb86389d, 0x3fef4d5022fcd91d],
    [0x3c8a6f4144a6c38d, 0x3fef463b88628cd6],
    [0x3c807a05b0e4047d, 0x3fef3f49917ddc96],
    [0x3c968efde3a8a894, 0x3fef387a6e756238],
    [0x3c875e18f274487d, 0x3fef31ce4fb2a63f],
    [0x3c80472b981fe7f2, 0x3fef2b4565e27cdd],
    [0xbc96b87b3f71085e, 0x3fef24dfe1f56381],
    [0x3c82f7e16d09ab31, 0x3fef1e9df51fdee1],
    [0xbc3d219b1a6fbffa, 0x3fef187fd0dad990],
    [0x3c8b3782720c0ab4, 0x3fef1285a6e4030b],
    [0x3c6e149289cecb8f, 0x3fef0cafa93e2f56],
    [0x3c834d754db0abb6, 0x3fef06fe0a31b715],
    [0x3c864201e2ac744c, 0x3fef0170fc4cd831],
    [0x3c8fdd395dd3f84a, 0x3feefc08b26416ff],
    [0xbc86a3803b8e5b04, 0x3feef6c55f929ff1],
    [0xbc924aedcc4b5068, 0x3feef1a7373aa9cb],
    [0xbc9907f81b512d8e, 0x3feeecae6d05d866],
    [0xbc71d1e83e9436d2, 0x3feee7db34e59ff7],
    [0xbc991919b3ce1b15, 0x3feee32dc313a8e5],
    [0x3c859f48a72a4c6d, 0x3feedea64c123422],
    [0xbc9312607a28698a, 0x3feeda4504ac801c],
    [0xbc58a78f4817895b, 0x3feed60a21f72e2a],
    [0xbc7c2c9b67499a1b, 0x3feed1f5d950a897],
    [0x3c4363ed60c2ac11, 0x3feece086061892d],
    [0x3c9666093b0664ef, 0x3feeca41ed1d0057],
    [0x3c6ecce1daa10379, 0x3feec6a2b5c13cd0],
    [0x3c93ff8e3f0f1230, 0x3feec32af0d7d3de],
    [0x3c7690cebb7aafb0, 0x3feebfdad5362a27],
    [0x3c931dbdeb54e077, 0x3feebcb299fddd0d],
    [0xbc8f94340071a38e, 0x3feeb9b2769d2ca7],
    [0xbc87deccdc93a349, 0x3feeb6daa2cf6642],
    [0xbc78dec6bd0f385f, 0x3feeb42b569d4f82],
    [0xbc861246ec7b5cf6, 0x3feeb1a4ca5d920f],
    [0x3c93350518fdd78e, 0x3feeaf4736b527da],
    [0x3c7b98b72f8a9b05, 0x3feead12d497c7fd],
    [0x3c9063e1e21c5409, 0x3feeab07dd485429],
    [0x3c34c7855019c6ea, 0x3feea9268a5946b7],
    [0x3c9432e62b64c035, 0x3feea76f15ad2148],
    [0xbc8ce44a6199769f, 0x3feea5e1b976dc09],
    [0xbc8c33c53bef4da8, 0x3feea47eb03a5585],
    [0xbc845378892be9ae, 0x3feea34634ccc320],
    [0xbc93cedd78565858, 0x3feea23882552225],
    [0x3c5710aa807e1964, 0x3feea155d44ca973],
    [0xbc93b3efbf5e2228, 0x3feea09e667f3bcd],
    [0xbc6a12ad8734b982, 0x3feea012750bdabf],
    [0xbc6367efb86da9ee, 0x3fee9fb23c651a2f],
    [0xbc80dc3d54e08851, 0x3fee9f7df9519484],
    [0xbc781f647e5a3ecf, 0x3fee9f75e8ec5f74],
    [0xbc86ee4ac08b7db0, 0x3fee9f9a48a58174],
    [0xbc8619321e55e68a, 0x3fee9feb564267c9],
    [0x3c909ccb5e09d4d3, 0x3feea0694fde5d3f],
    [0xbc7b32dcb94da51d, 0x3feea11473eb0187],
    [0x3c94ecfd5467c06b, 0x3feea1ed0130c132],
    [0x3c65ebe1abd66c55, 0x3feea2f336cf4e62],
    [0xbc88a1c52fb3cf42, 0x3feea427543e1a12],
    [0xbc9369b6f13b3734, 0x3feea589994cce13],
    [0xbc805e843a19ff1e, 0x3feea71a4623c7ad],
    [0xbc94d450d872576e, 0x3feea8d99b4492ed],
    [0x3c90ad675b0e8a00, 0x3feeaac7d98a6699],
    [0x3c8db72fc1f0eab4, 0x3feeace5422aa0db],
    [0xbc65b6609cc5e7ff, 0x3feeaf3216b5448c],
    [0x3c7bf68359f35f44, 0x3feeb1ae99157736],
    [0xbc93091fa71e3d83, 0x3feeb45b0b91ffc6],
    [0xbc5da9b88b6c1e29, 0x3feeb737b0cdc5e5],
    [0xbc6c23f97c90b959, 0x3feeba44cbc8520f],
    [0xbc92434322f4f9aa, 0x3feebd829fde4e50],
    [0xbc85ca6cd7668e4b, 0x3feec0f170ca07ba],
    [0x3c71affc2b91ce27, 0x3feec49182a3f090],
    [0x3c6dd235e10a73bb, 0x3feec86319e32323],
    [0xbc87c50422622263, 0x3feecc667b5de565],
    [0x3c8b1c86e3e231d5, 0x3feed09bec4a2d33],
    [0xbc91bbd1d3bcbb15, 0x3feed503b23e255d],
    [0x3c90cc319cee31d2, 0x3feed99e1330b358],
    [0x3c8469846e735ab3, 0x3feede6b5579fdbf],
    [0xbc82dfcd978e9db4, 0x3feee36bbfd3f37a],
    [0x3c8c1a7792cb3387, 0x3feee89f995ad3ad],
    [0xbc907b8f4ad1d9fa, 0x3feeee07298db666],
    [0xbc55c3d956dcaeba, 0x3feef3a2b84f15fb],
    [0xbc90a40e3da6f640, 0x3feef9728de5593a],
    [0xbc68d6f438ad9334, 0x3feeff76f2fb5e47],
    [0xbc91eee26b588a35, 0x3fef05b030a1064a],
    [0x3c74ffd70a5fddcd, 0x3fef0c1e904bc1d2],
    [0xbc91bdfbfa9298ac, 0x3fef12c25bd71e09],
    [0x3c736eae30af0cb3, 0x3fef199bdd85529c],
    [0x3c8ee3325c9ffd94, 0x3fef20ab5fffd07a],
    [0x3c84e08fd10959ac, 0x3fef27f12e57d14b],
    [0x3c63cdaf384e1a67, 0x3fef2f6d9406e7b5],
    [0x3c676b2c6c921968, 0x3fef3720dcef9069],
    [0xbc808a1883ccb5d2, 0x3fef3f0b555dc3fa],
    [0xbc8fad5d3ffffa6f, 0x3fef472d4a07897c],
    [0xbc900dae3875a949, 0x3fef4f87080d89f2],
    [0x3c74a385a63d07a7, 0x3fef5818dcfba487],
    [0xbc82919e2040220f, 0x3fef60e316c98398],
    [0x3c8e5a50d5c192ac, 0x3fef69e603db3285],
    [0x3c843a59ac016b4b, 0x3fef7321f301b460],
    [0xbc82d52107b43e1f, 0x3fef7c97337b9b5f],
    [0xbc892ab93b470dc9, 0x3fef864614f5a129],
    [0x3c74b604603a88d3, 0x3fef902ee78b3ff6],
    [0x3c83c5ec519d7271, 0x3fef9a51fbc74c83],
    [0xbc8ff7128fd391f0, 0x3fefa4afa2a490da],
    [0xbc8dae98e223747d, 0x3fefaf482d8e67f1],
    [0x3c8ec3bc41aa2008, 0x3fefba1bee615a27],
    [0x3c842b94c3a9eb32, 0x3fefc52b376bba97],
    [0x3c8a64a931d185ee, 0x3fefd0765b6e4540],
    [0xbc8e37bae43be3ed, 0x3fefdbfdad9cbe14],
    [0x3c77893b4d91cd9d, 0x3fefe7c1819e90d8],
    [0x3c5305c14160cc89, 0x3feff3c22b8f71f1],
];

/// e^x for every x of `xs`, in place: `f64::exp(x)` in every bit, four at a time where the CPU has
/// AVX2 and FMA and [`agrees_with_libm`] (not under [`super::simd::baseline`]).
pub fn exp_in_place(xs: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if vector_path() {
            // SAFETY: `vector_path` found AVX2 and FMA, all `exp_avx2` needs of the CPU.
            unsafe { exp_avx2(xs) };
            return;
        }
    }
    for x in xs.iter_mut() {
        *x = x.exp();
    }
}

/// Whether [`exp_in_place`] takes its vector path on this thread.
pub fn vector_path() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        super::simd::avx2() && std::is_x86_feature_detected!("fma") && agrees_with_libm()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the vector path gives `f64::exp`'s bits on 4,096 fixed inputs ([`check_inputs`]):
/// the edges of the fast path and of [`UNDERFLOW`] and the special values, then an eighth spread
/// over [−3000, −800] (where +0 is returned without libm), an eighth over [−745, 709] and the
/// rest over the kernels' range [−100, 0]. Computed once per process.
pub fn agrees_with_libm() -> bool {
    static AGREES: OnceLock<bool> = OnceLock::new();
    *AGREES.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if !(std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")) {
                return false;
            }
            let xs = check_inputs();
            let mut v = xs.clone();
            // SAFETY: AVX2 and FMA were found just above.
            unsafe { exp_avx2(&mut v) };
            xs.iter()
                .zip(&v)
                .all(|(x, e)| x.exp().to_bits() == e.to_bits())
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// The self-check's inputs (deterministic): a multiplicative congruential walk over [−100, 0],
/// [−745, 709] and [−3000, −800], and the edges.
fn check_inputs() -> Vec<f64> {
    let mut xs = vec![
        0.0,
        -0.0,
        2f64.powi(-54),
        -(2f64.powi(-54)),
        2f64.powi(-55),
        511.999,
        -511.999,
        512.0,
        -512.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        UNDERFLOW,
        f64::from_bits(UNDERFLOW.to_bits() - 1),
        f64::from_bits(UNDERFLOW.to_bits() + 1),
        -1e300,
        f64::MIN,
    ];
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    while xs.len() < 4096 {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let u = (state >> 11) as f64 / (1u64 << 53) as f64;
        xs.push(if xs.len() % 8 == 0 {
            -3000.0 + 2200.0 * u
        } else if xs.len() % 4 == 0 {
            -745.0 + 1454.0 * u
        } else {
            -100.0 * u
        });
    }
    xs
}

/// Inputs at or below this give +0 (e^−746 is under half the least subnormal, 2⁻¹⁰⁷⁵, so it
/// rounds to zero, as libm's underflow path returns it; the self-check covers the range).
const UNDERFLOW: f64 = -746.0;

/// The vector path, four lanes at a time: the polynomial on the fast path (2⁻⁵⁴ ≤ |x| < 512), +0
/// at or below [`UNDERFLOW`] (−∞ included), `f64::exp` for any other lane (only those lanes) and
/// for the last few inputs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn exp_avx2(xs: &mut [f64]) {
    use std::arch::x86_64::*;
    let splat = _mm256_set1_pd;
    let (lo, hi) = (splat(2f64.powi(-54)), splat(512.0));
    let abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
    let idx_mask = _mm256_set1_epi64x(127);
    let table = TABLE.as_ptr().cast::<i64>();
    let mut chunks = xs.chunks_exact_mut(4);
    for c in &mut chunks {
        // SAFETY: `c` holds four f64s; unaligned loads and stores are allowed.
        let x = unsafe { _mm256_loadu_pd(c.as_ptr()) };
        let a = _mm256_and_pd(x, abs_mask);
        let fast = _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(a, lo),
            _mm256_cmp_pd::<_CMP_LT_OQ>(a, hi),
        );
        let under = _mm256_cmp_pd::<_CMP_LE_OQ>(x, splat(UNDERFLOW));
        let (fast_lanes, under_lanes) = (_mm256_movemask_pd(fast), _mm256_movemask_pd(under));
        if fast_lanes | under_lanes == 0 {
            for v in c.iter_mut() {
                *v = v.exp();
            }
            continue;
        }
        let z = _mm256_fmadd_pd(x, splat(INV_LN2_N), splat(SHIFT));
        let ki = _mm256_castpd_si256(z);
        let kd = _mm256_sub_pd(z, splat(SHIFT));
        let r = _mm256_fmadd_pd(kd, splat(NEG_LN2_HI_N), x);
        let r = _mm256_fmadd_pd(kd, splat(NEG_LN2_LO_N), r);
        let idx = _mm256_slli_epi64::<1>(_mm256_and_si256(ki, idx_mask));
        // SAFETY: every index is 2k or 2k + 1 with k ≤ 127, within the table's 256 u64s.
        let (tail, sbits) = unsafe {
            (
                _mm256_i64gather_epi64::<8>(table, idx),
                _mm256_i64gather_epi64::<8>(table.add(1), idx),
            )
        };
        let sbits = _mm256_add_epi64(sbits, _mm256_slli_epi64::<45>(ki));
        let p23 = _mm256_fmadd_pd(r, splat(C3), splat(C2));
        let t = _mm256_add_pd(r, _mm256_castsi256_pd(tail));
        let r2 = _mm256_mul_pd(r, r);
        let p45 = _mm256_fmadd_pd(r, splat(C5), splat(C4));
        let q = _mm256_fmadd_pd(p23, r2, t);
        let r4 = _mm256_mul_pd(r2, r2);
        let tmp = _mm256_fmadd_pd(r4, p45, q);
        let scale = _mm256_castsi256_pd(sbits);
        let e = _mm256_fmadd_pd(scale, tmp, scale);
        let e = _mm256_blendv_pd(e, _mm256_setzero_pd(), under);
        // The lanes neither on the fast path nor underflowing (what the vector computed there
        // is discarded) are libm's, from their inputs, kept only when there are such lanes.
        let rest = !(fast_lanes | under_lanes) & 0b1111;
        let inputs = (rest != 0).then(|| [c[0], c[1], c[2], c[3]]);
        // SAFETY: as for the load.
        unsafe { _mm256_storeu_pd(c.as_mut_ptr(), e) };
        if let Some(inputs) = inputs {
            for (lane, (v, x)) in c.iter_mut().zip(inputs).enumerate() {
                if rest & (1 << lane) != 0 {
                    *v = x.exp();
                }
            }
        }
    }
    for v in chunks.into_remainder() {
        *v = v.exp();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The constants are those of the method: 128/ln 2, −ln 2/128 = hi + lo, 1.5·2⁵², and
    /// s_k (1 + t_k) = 2^(k/128), checked here in double precision where it can be.
    #[test]
    fn constants_and_table_are_the_methods() {
        assert!((INV_LN2_N - 128.0 / std::f64::consts::LN_2).abs() < 1e-12);
        let ln2_n = -std::f64::consts::LN_2 / 128.0;
        assert_eq!((NEG_LN2_HI_N + NEG_LN2_LO_N).to_bits(), ln2_n.to_bits());
        assert_eq!(NEG_LN2_HI_N.to_bits() & 0x1fff, 0);
        assert_eq!(SHIFT.to_bits(), (1.5 * 2f64.powi(52)).to_bits());
        for (k, [t, s]) in TABLE.iter().enumerate() {
            let scale = f64::from_bits(s.wrapping_add((k as u64) << 45));
            let want = (k as f64 / 128.0).exp2();
            assert!((scale - want).abs() <= want * f64::EPSILON, "scale {k}");
            assert!(f64::from_bits(*t).abs() < f64::EPSILON, "tail {k}");
        }
    }
}
