"""Components shared by methods: point tracking, joint fitting."""
