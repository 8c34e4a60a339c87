//! LTL formulas: parser, compiler to three-valued (LTL3) monitors, vectorised monitor bank.
