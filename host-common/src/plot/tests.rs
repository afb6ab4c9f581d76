//! Tests of the figure helpers.

use super::*;

#[test]
fn wrap_keeps_words_whole() {
    assert_eq!(wrap("a bb ccc dddd", 6), ["a bb", "ccc", "dddd"]);
    assert_eq!(wrap("", 6), Vec::<String>::new());
    assert_eq!(wrap("abcdefgh", 4), ["abcdefgh"]);
}

#[test]
fn ranges_and_decimals() {
    assert_eq!(data_range(std::iter::empty()), (0.0, 1.0));
    let (lo, hi) = data_range([1.0, 3.0].into_iter());
    assert!(lo < 1.0 && hi > 3.0);
    let (lo, hi) = data_range([2.0, 2.0].into_iter());
    assert!(lo < 2.0 && hi > 2.0);
    assert_eq!(decimals(100.0), 0);
    assert_eq!(decimals(5.0), 1);
    assert_eq!(decimals(0.05), 3);
}
